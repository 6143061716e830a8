# Purpose: the paper's DDPG as published (section III), for reproduction; it does not learn on this robot.
# The paper's DDPG (section III): 400-300 CReLU + batch norm, tau 0.001, replay 5e5, uniform
# sampling, decaying Gaussian noise, the paper's 20-value state.
preset: paper
env:
  state: paper
  motion: start            # Eq. (4)'s motion term as the text defines it, norm(q - q_start), though this state
                           # does not hold q_start; read per step (`step`) it stopped the paper's networks
                           # learning under TD3 and hindsight (docs/research/18_paper_divergence_bisected.md, finding 14)
learner:
  hidden: "400,300"
  activation: crelu
  batch_norm: true
  actor_lr: 0.0001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.001
  batch_size: 64
  twin_critics: false
  target_noise: 0.0
  policy_delay: 1
replay:
  capacity: 500000
  sampler: uniform
  her_fraction: 0.0
noise:
  sigma_start: 0.3
  sigma_min: 0.05
  decay_steps: 500000
train:
  total_steps: 1500000
  warmup_steps: 5000
  eval_every: 25000
  eval_trials: 100
  checkpoint_every: 50000
  best_tolerance: 0.02      # policy_best.bin is picked on the paper's measure, success at 2 cm
