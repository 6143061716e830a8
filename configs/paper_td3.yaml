# Purpose: the paper's networks (400-300 CReLU) trained so they learn here; use it for the paper's figure.
# The paper's networks and optimiser with the four additions that made them learn on this robot
# (`paper.yaml` is the paper, and it does not learn here; docs/research/17_paper_preset_diagnosis.md,
# 18_paper_divergence_bisected.md and 22_paper_td3_shield.md, findings 13, 14 and 18): TD3's critic
# (twin critics, target policy smoothing, actor every 2nd update), hindsight goal relabeling, the
# goal-relative guarded state, and -kappa on top of the shaped terms. Everything else is
# paper.yaml's: 400-300 CReLU with batch norm, tau 0.001, Adam 1e-4 / 1e-3, gamma 0.99, batch 64,
# Eq. (4) with the motion term from the episode's start, the decaying Gaussian noise. Raw, its
# policies learn to reach and to hurry: more of their trials make an unsafe step as training goes
# on. Through the safety shield (`poise eval --shield`, actor/safety_shield.h) they meet the
# paper's 90% at 2 cm (figures: docs/research/22_paper_td3_shield.md).
preset: paper_td3
env:
  state: guarded
  motion: start
  unsafe_penalty: add
learner:
  hidden: "400,300"
  activation: crelu
  batch_norm: true
  actor_lr: 0.0001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.001
  batch_size: 64
  twin_critics: true
  target_noise: 0.2
  target_noise_clip: 0.5
  policy_delay: 2
replay:
  capacity: 500000
  sampler: uniform
  her_fraction: 0.8
noise:
  sigma_start: 0.3
  sigma_min: 0.05
  decay_steps: 500000
train:
  total_steps: 205000      # what was measured (three seeds); longer was not
  warmup_steps: 5000
  eval_every: 25000
  eval_trials: 100
  checkpoint_every: 50000
  best_tolerance: 0.02      # policy_best.bin is picked on the paper's measure, success at 2 cm
