# The faster preset: TD3 (twin critics, target policy smoothing, delayed actor updates) with
# hindsight goal relabeling at sample time, the goal-relative guided state, smaller ReLU
# networks and a larger batch. Same environment and reward as the paper preset.
preset: fast
env:
  state: guided            # extended (goal-relative terms, velocity, J^T (goal - hand), J), direction and
                           # log-distance terms readable near the goal, and the limit-weighted damped
                           # least-squares step towards it (common/environment.h); docs/learning.md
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
