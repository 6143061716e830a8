// Agent: the actor-critic learner in LibTorch (paper section III: DDPG, Eqs. 5-7), with the TD3
// options of LearnerConfig (twin critics, target policy smoothing, delayed actor updates).
//
// Contract: owns its networks, target networks and Adam optimizers; update() takes one sampled
// batch (row-major float arrays, replay/replay_buffer.h) and returns the metrics and per-row TD
// errors (for prioritized replay). With learner.residual the actor network is a correction to the
// classical base action (actor/dls_baseline.h), and act(), update() and the export all add it.
// exportPolicy() converts the actor to the Eigen Policy that
// actors and the IK server run. Checkpoints hold networks, optimizers, counters and RNG state,
// written atomically with a checksum. Not thread-safe: one learner thread owns it.
// This header includes torch: include it only from learner code and its tests.
#pragma once

#include <torch/torch.h>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "actor/dls_baseline.h"
#include "actor/policy.h"
#include "learner/learner_config.h"
#include "replay/replay_buffer.h"

namespace poise {

// A hidden block: Linear -> [BatchNorm | LayerNorm] -> ReLU or CReLU (CReLU doubles the width).
// Batch norm acts on the layers before `extra` joins; layer norm on every layer.
enum class TrunkNorm { kNone, kBatch, kLayer };
struct MlpTrunkImpl : torch::nn::Module {
  MlpTrunkImpl(int in, const std::vector<int>& widths, TrunkNorm norm, bool crelu, int extra_input_at = -1, int extra = 0);
  // `extra` (the action, for the critic) is concatenated before hidden layer `extra_input_at`.
  torch::Tensor forward(torch::Tensor x, torch::Tensor extra = {});
  int outputWidth() const { return out_width_; }
  torch::nn::ModuleList linears, norms, layer_norms;
  bool crelu;
  int extra_input_at;
  int out_width_ = 0;
};
TORCH_MODULE(MlpTrunk);

struct ActorImpl : torch::nn::Module {
  ActorImpl(int state, int action, double bound, const LearnerConfig& c);
  torch::Tensor forward(torch::Tensor s);  // tanh-bounded, scaled to +-bound
  torch::Tensor preActivation(torch::Tensor s);  // the head's output before tanh
  MlpTrunk trunk{nullptr};
  torch::nn::Linear head{nullptr};
  double bound;
};
TORCH_MODULE(Actor);

struct CriticImpl : torch::nn::Module {
  // Paper/DDPG layout: the action joins after the first hidden layer. Actions enter normalised to
  // [-1, 1] (divided by the bound): at the raw 0.05 rad scale the critic barely sees the action,
  // its gradient dQ/da is noise, and the actor drifts to saturated, random motion.
  CriticImpl(int state, int action, double bound, const LearnerConfig& c);
  torch::Tensor forward(torch::Tensor s, torch::Tensor a);  // a in action units (+-bound)
  MlpTrunk trunk{nullptr};
  double inv_bound;
  torch::nn::Linear head{nullptr};
};
TORCH_MODULE(Critic);

struct UpdateMetrics {
  double critic_loss = 0.0, actor_loss = 0.0, mean_q = 0.0;
  bool actor_updated = false;
  std::vector<float> td_errors;  // |y - Q1| per row
  std::vector<float> q_values;   // Q1(s, a) per row
  int targets_out_of_range = 0;  // rows whose TD target (before any clip) lies outside the value range
  // Actor updates only: entries of the actor's (executed) actions on the batch within 5% of the
  // action bound, out of actions_counted.
  int actions_near_bound = 0, actions_counted = 0;
};

// target <- tau * source + (1 - tau) * target, for parameters and buffers (paper Eq. 7).
void softUpdate(torch::nn::Module& target, const torch::nn::Module& source, double tau);

class Agent {
 public:
  Agent(int state_size, int action_size, double action_bound, LearnerConfig config);
  // The feasible return range (ReachEnv::valueRange): counted in UpdateMetrics, and the TD target
  // clipped to it with learner.target_clip. Until set the range is unbounded.
  void setValueRange(double q_min, double q_max);
  UpdateMetrics update(const SampleBatch& batch);
  Policy exportPolicy(PolicyMeta meta) const;
  // Eval-mode action for a batch of states (rows), for tests and diagnostics.
  torch::Tensor act(const torch::Tensor& states);

  Status saveCheckpoint(const std::string& path, const std::string& extra_state) const;
  // Restores networks, optimizers and counters; returns the extra state string saved with them.
  Result<std::string> loadCheckpoint(const std::string& path);

  uint64_t updates() const { return updates_; }
  const LearnerConfig& config() const { return config_; }
  bool residual() const { return config_.residual != "none"; }
  Actor& actor() { return actor_; }
  Critic& critic() { return critic1_; }

 private:
  int state_size_, action_size_;
  double bound_;
  DlsBaselineConfig base_;  // the residual base for this state's layout (actor/dls_baseline.h)
  LearnerConfig config_;
  Actor actor_{nullptr}, actor_target_{nullptr};
  Critic critic1_{nullptr}, critic2_{nullptr}, critic1_target_{nullptr}, critic2_target_{nullptr};
  std::unique_ptr<torch::optim::Adam> actor_opt_, critic_opt_;
  uint64_t updates_ = 0;
  double q_min_ = -std::numeric_limits<double>::infinity(), q_max_ = std::numeric_limits<double>::infinity();
  // Running state statistics (float64, Chan's parallel update) when normalize_states is on.
  torch::Tensor state_mean_, state_m2_;
  double state_count_ = 0.0;
  torch::Tensor normalize(const torch::Tensor& s) const;
  // Residual: the base controller's actions for `rows` raw states (row-major) with each row's
  // clip (the action bound, or the base's ramped cap with residual_clip "ramp"), and the executed
  // action clip(base + correction) (the correction itself when base is undefined).
  struct BaseActions {
    torch::Tensor action, clip, scale;  // rows x action_size, rows x 1 (the clip), rows x 1 (the correction's factor)
  };
  BaseActions baseActions(const float* states, int64_t rows) const;
  torch::Tensor withBase(const torch::Tensor& correction, const BaseActions& base) const;
  // Every network with its checkpoint key, so save and load cannot drift apart.
  std::vector<std::pair<std::string, torch::nn::Module*>> namedNetworks() const;
  void observeStates(const torch::Tensor& s);
};

// Parses "400,300" into widths; errors name learner.hidden.
Result<std::vector<int>> parseWidths(const std::string& text);

// Which BLAS LibTorch's process has loaded ("openblas", "reference", or "unknown"), from /proc/self/maps.
std::string loadedBlas();
// Raises glibc's mmap and trim thresholds so large tensors are not returned to the OS on every free
// (2.3x faster training here, DESIGN.md section 6). Call once at learner start-up.
void tuneMallocForTraining();

}  // namespace poise
