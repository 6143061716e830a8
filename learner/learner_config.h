// LearnerConfig: the hyperparameters of the actor-critic update, one struct for every preset.
// Presets are YAML files (configs/paper.yaml, configs/fast.yaml) that set these fields; there is
// no code fork between them. LibTorch-free so launchers and CLIs can include it.
#pragma once

#include <string>

#include "common/config.h"

namespace poise {

struct LearnerConfig {
  std::string hidden = "400,300";   // widths of the two hidden layers (paper: 400, 300)
  std::string activation = "crelu"; // "crelu" (paper) or "relu"
  bool batch_norm = true;           // paper: batch normalization after each hidden linear layer
  // Layer normalisation after every hidden linear layer of the critic ("critic"), the actor
  // ("actor"), both or neither ("none"). A batch-normalised critic trains on batch statistics
  // while its target runs on polyak-copied running ones, the setup the off-policy literature
  // reports as unstable (CrossNorm; RLPD and PQN put layer norm in the critic instead). Exclusive
  // with batch_norm on the same network.
  std::string layer_norm = "none";
  double actor_lr = 1e-4;
  double critic_lr = 1e-3;
  double gamma = 0.99;
  double tau = 0.001;               // paper Eq. (7)
  int batch_size = 64;
  bool twin_critics = false;        // TD3: clipped double Q
  double target_noise = 0.0;        // TD3 target policy smoothing, fraction of the action bound
  double target_noise_clip = 0.5;   // fraction of the action bound
  int policy_delay = 1;             // TD3: actor and targets update every policy_delay critic updates
  double critic_grad_clip = 0.0;    // 0 = off
  double critic_weight_decay = 0.0; // L2 on the critic's parameters (DDPG used 1e-2); on the paper preset it
                                    // did not stop the critic's overestimation (docs/research/17_paper_preset_diagnosis.md, finding 13)
  double action_l2 = 0.0;           // actor loss += action_l2 * mean((a / bound)^2): keeps the actor off the
                                    // corners of the action box where a ReLU critic extrapolates upwards (HER's fix)
  double preact_l2 = 0.0;           // actor loss += preact_l2 * mean(pre-tanh output^2): against saturated,
                                    // bang-bang actions (their tanh gradient vanishes, so action_l2 cannot)
  bool normalize_states = false;    // running mean/std normalisation of the state (exported as the first layer)
  double state_clip = 0.0;          // > 0: the normalised state clipped to +-state_clip (HER: 5), so a rarely
                                    // non-zero entry cannot arrive as 10 sigma; needs normalize_states
  // Clip the TD target to the feasible return range of the environment's reward (the range given
  // by Agent::setValueRange, computed from the env config: common/environment.h valueRange), as
  // the hindsight reference implementation clips to [-1/(1-gamma), 0]: a critic that extrapolates
  // outside it cannot feed its own error back through the target.
  bool target_clip = false;
  // "none", or "dls": residual RL, the actor outputs a correction added to the classical step of
  // actor/dls_baseline.h (computed from the guarded layout's state), action_l2 then applies to
  // the correction. The critic still scores the whole, executed action, so hindsight relabeling
  // needs nothing new: the base follows the relabeled state.
  std::string residual = "none";
  double residual_speed = 0.5;      // the base's speed cap, fraction of the action bound
  int residual_ramp_steps = 20;     // the base's ramp from rest
  double residual_limit_gain = 0.0; // the base's null-space joint-limit avoidance (0 = off)
  std::string residual_ramp_on = "hand";  // the base's ramp caps the hand step ("hand") or the summed step ("sum")
  std::string residual_clip = "bound";    // base + correction clipped to the action bound ("bound") or the base's ramped cap ("ramp")
  std::string residual_correction = "fixed";  // the correction's bound: residual_scale of the action bound ("fixed") or of the base's ramped cap ("ramped")
  double residual_scale = 1.0;      // the correction's bound, as a fraction of the action bound
  // Divide the actor's -Q term by the batch's mean |Q| (held constant), as TD3+BC does, so that
  // action_l2 keeps the same weight against it whatever the return's scale: without it a Q of
  // ~100 outweighs action_l2 20 by orders of magnitude and the correction follows the critic's
  // action gradient wherever it points (docs/research/25_learning_against_its_base.md).
  bool actor_q_normalize = false;
  int actor_burn_in = 0;            // critic-only updates before the actor's first: the untrained critic's
                                    // gradient would first pull a residual actor off its (good) base
  uint64_t seed = 1;

  void bind(ConfigBinder& b, const std::string& p = "learner.") {
    b.bind(p + "hidden", &hidden);
    b.bind(p + "activation", &activation);
    b.bind(p + "batch_norm", &batch_norm);
    b.bind(p + "layer_norm", &layer_norm);
    b.bind(p + "state_clip", &state_clip);
    b.bind(p + "target_clip", &target_clip);
    b.bind(p + "actor_lr", &actor_lr);
    b.bind(p + "critic_lr", &critic_lr);
    b.bind(p + "gamma", &gamma);
    b.bind(p + "tau", &tau);
    b.bind(p + "batch_size", &batch_size);
    b.bind(p + "twin_critics", &twin_critics);
    b.bind(p + "target_noise", &target_noise);
    b.bind(p + "target_noise_clip", &target_noise_clip);
    b.bind(p + "policy_delay", &policy_delay);
    b.bind(p + "critic_grad_clip", &critic_grad_clip);
    b.bind(p + "critic_weight_decay", &critic_weight_decay);
    b.bind(p + "action_l2", &action_l2);
    b.bind(p + "preact_l2", &preact_l2);
    b.bind(p + "normalize_states", &normalize_states);
    b.bind(p + "residual", &residual);
    b.bind(p + "residual_speed", &residual_speed);
    b.bind(p + "residual_ramp_steps", &residual_ramp_steps);
    b.bind(p + "residual_limit_gain", &residual_limit_gain);
    b.bind(p + "residual_ramp_on", &residual_ramp_on);
    b.bind(p + "residual_clip", &residual_clip);
    b.bind(p + "residual_correction", &residual_correction);
    b.bind(p + "actor_burn_in", &actor_burn_in);
    b.bind(p + "actor_q_normalize", &actor_q_normalize);
    b.bind(p + "residual_scale", &residual_scale);
    b.bind(p + "seed", &seed);
  }
  Status validate() const;
  bool criticLayerNorm() const { return layer_norm == "critic" || layer_norm == "both"; }
  bool actorLayerNorm() const { return layer_norm == "actor" || layer_norm == "both"; }
};

}  // namespace poise
