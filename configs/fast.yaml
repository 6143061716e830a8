# Purpose: the most accurate policy in the least time; the preset to train your own robot with.
# The faster preset: TD3 (twin critics, target policy smoothing, delayed actor updates) with
# hindsight goal relabeling at sample time, the goal-relative guarded state, smaller ReLU
# networks and a larger batch, and a residual actor: a small learned correction on the classical
# step the state carries, with that step's ramp on the summed step and the sum clipped to the
# ramp's cap. Same environment and reward as the paper preset. Three seeds, 300 held-out trials,
# 1 cm at 250k env steps: 94.3-95.7%, mean 95.1% raw (its base alone 95.3%); the shipped policy
# (seed 1, 250k) 95.7% raw, 96.3% through the shield (docs/research/21_residual_long_shipped.md, finding 17).
preset: fast
env:
  state: guarded           # extended (goal-relative terms, velocity, J^T (goal - hand), J), direction and
                           # log-distance terms readable near the goal, the limit-weighted damped
                           # least-squares step towards it, the CoM's null-space step and the nearest
                           # capsule pair's collision damper (common/environment.h); docs/presets.md
  unsafe_penalty: add      # -kappa on top of distance and motion, so the distance gradient survives unsafe steps
learner:
  hidden: "256,256"
  activation: relu
  batch_norm: false
  actor_lr: 0.001
  critic_lr: 0.001
  gamma: 0.98
  tau: 0.005
  batch_size: 256
  twin_critics: true
  target_noise: 0.2
  target_noise_clip: 0.5
  policy_delay: 2
  normalize_states: true   # running mean/std, exported as the policy's first layer
  action_l2: 20.0          # keeps the actor off the action box's corners (measured on the tiny task: 32% vs 4% at 5 cm after 20k steps with 1.0)
  residual: dls            # the actor adds a correction to the guarded yardstick's step (actor/dls_baseline.h)
  residual_limit_gain: 0.75  # the base's joint-limit step (picked on the selection trials)
  # The shipped policy's base and composition (findings 15-17): the base's ramp on the summed
  # step (the hand-step ramp, `hand`, was the shipped policy's before), the sum clipped to that
  # ramp's cap so the correction cannot jump from rest (`bound` clips to the action bound), and a
  # correction bounded by a fixed fraction of the bound (`ramped` scales it by the cap: a lower
  # ceiling, two seeds).
  residual_ramp_on: sum
  residual_clip: ramp
  residual_correction: fixed
  residual_scale: 0.1      # the correction's bound, 0.1 of the action bound: unbounded, it learned to undo its base
  actor_burn_in: 20000     # critic-only updates first, so the untrained critic does not pull the actor off its base
replay:
  capacity: 500000
  sampler: uniform
  her_fraction: 0.8
noise:
  sigma_start: 0.3
  sigma_min: 0.1
  decay_steps: 100000
train:
  total_steps: 300000
  warmup_steps: 5000
  eval_every: 25000
  eval_trials: 100
  checkpoint_every: 50000
  best_tolerance: 0.01      # policy_best.bin is picked on success at 1 cm, the preset's target
