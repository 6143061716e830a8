#include "learner/agent.h"

#include <ATen/CPUGeneratorImpl.h>
#include <malloc.h>

#include <fstream>
#include <sstream>

#include "actor/dls_baseline.h"
#include "common/atomic_file.h"

namespace poise {
namespace {

constexpr char kCheckpointTag[8] = {'P', 'O', 'I', 'S', 'E', 'C', 'K', '1'};

torch::Tensor activate(const torch::Tensor& x, bool crelu) {
  return crelu ? torch::cat({torch::relu(x), torch::relu(-x)}, 1) : torch::relu(x);
}

Eigen::MatrixXd toEigen(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().to(torch::kFloat64).contiguous();
  const int64_t rows = c.dim() == 1 ? c.size(0) : c.size(0), cols = c.dim() == 1 ? 1 : c.size(1);
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(c.data_ptr<double>(), rows, cols);
}

}  // namespace

Status LearnerConfig::validate() const {
  auto w = parseWidths(hidden);
  if (!w.ok()) return w.status();
  if (activation != "crelu" && activation != "relu") return invalidArgument("learner.activation: expected crelu or relu, got '" + activation + "'");
  if (!(tau > 0 && tau <= 1)) return invalidArgument("learner.tau: must be in (0, 1]");
  if (!(gamma >= 0 && gamma < 1)) return invalidArgument("learner.gamma: must be in [0, 1)");
  if (layer_norm != "none" && layer_norm != "critic" && layer_norm != "actor" && layer_norm != "both")
    return invalidArgument("learner.layer_norm: expected none, critic, actor or both, got '" + layer_norm + "'");
  if (!(state_clip >= 0 && std::isfinite(state_clip))) return invalidArgument("learner.state_clip: must be >= 0 (0 = off)");
  if (state_clip > 0 && !normalize_states) return invalidArgument("learner.state_clip: clips the normalised state; set learner.normalize_states=true");
  if (!(preact_l2 >= 0 && std::isfinite(preact_l2))) return invalidArgument("learner.preact_l2: must be >= 0 (0 = off)");
  if (batch_size < 2) return invalidArgument("learner.batch_size: must be >= 2 (batch normalization needs a batch)");
  if (policy_delay < 1) return invalidArgument("learner.policy_delay: must be >= 1");
  if (!(actor_lr > 0 && critic_lr > 0)) return invalidArgument("learner.actor_lr/critic_lr: must be > 0");
  if (!(critic_weight_decay >= 0 && critic_weight_decay < 1)) return invalidArgument("learner.critic_weight_decay: must be in [0, 1)");
  if (residual != "none" && residual != "dls") return invalidArgument("learner.residual: expected none or dls, got '" + residual + "'");
  if (!(residual_speed > 0 && residual_speed <= 1)) return invalidArgument("learner.residual_speed: must be in (0, 1]");
  if (residual_ramp_steps < 0 || residual_ramp_steps > 1000000) return invalidArgument("learner.residual_ramp_steps: must be in [0, 1000000]");
  if (!(residual_limit_gain >= 0 && residual_limit_gain <= 2)) return invalidArgument("learner.residual_limit_gain: must be in [0, 2]");
  if (residual_ramp_on != "hand" && residual_ramp_on != "sum")
    return invalidArgument("learner.residual_ramp_on: expected 'hand' or 'sum', got '" + residual_ramp_on + "'");
  if (residual_clip != "bound" && residual_clip != "ramp")
    return invalidArgument("learner.residual_clip: expected 'bound' or 'ramp', got '" + residual_clip + "'");
  if (residual_correction != "fixed" && residual_correction != "ramped")
    return invalidArgument("learner.residual_correction: expected 'fixed' or 'ramped', got '" + residual_correction + "'");
  if (actor_burn_in < 0) return invalidArgument("learner.actor_burn_in: must be >= 0");
  if (!(residual_scale > 0 && residual_scale <= 1)) return invalidArgument("learner.residual_scale: must be in (0, 1]");
  return Status::Ok();
}

Result<std::vector<int>> parseWidths(const std::string& text) {
  std::vector<int> widths;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v <= 0 || v > 4096) return invalidArgument("learner.hidden: expected widths like 400,300, got '" + text + "'");
    widths.push_back(static_cast<int>(v));
  }
  if (widths.size() != 2) return invalidArgument("learner.hidden: expected two hidden widths, got '" + text + "'");
  return widths;
}

MlpTrunkImpl::MlpTrunkImpl(int in, const std::vector<int>& widths, TrunkNorm norm, bool cr, int extra_at, int extra)
    : crelu(cr), extra_input_at(extra_at) {
  int width = in;
  for (size_t i = 0; i < widths.size(); ++i) {
    if (static_cast<int>(i) == extra_at) width += extra;
    linears->push_back(torch::nn::Linear(width, widths[i]));
    // Batch norm on the layers before the action joins (all of them for the actor).
    if (norm == TrunkNorm::kBatch && (extra_at < 0 || static_cast<int>(i) < extra_at)) norms->push_back(torch::nn::BatchNorm1d(widths[i]));
    if (norm == TrunkNorm::kLayer) layer_norms->push_back(torch::nn::LayerNorm(torch::nn::LayerNormOptions({widths[i]})));
    width = crelu ? 2 * widths[i] : widths[i];
  }
  out_width_ = width;
  register_module("linears", linears);
  register_module("norms", norms);
  // Registered only when used, so checkpoints of batch-norm networks keep their keys.
  if (norm == TrunkNorm::kLayer) register_module("layer_norms", layer_norms);
}

torch::Tensor MlpTrunkImpl::forward(torch::Tensor x, torch::Tensor extra) {
  for (size_t i = 0; i < linears->size(); ++i) {
    if (static_cast<int>(i) == extra_input_at) x = torch::cat({x, extra}, 1);
    x = linears[i]->as<torch::nn::Linear>()->forward(x);
    if (i < norms->size()) x = norms[i]->as<torch::nn::BatchNorm1d>()->forward(x);
    if (i < layer_norms->size()) x = layer_norms[i]->as<torch::nn::LayerNorm>()->forward(x);
    x = activate(x, crelu);
  }
  return x;
}

static TrunkNorm trunkNorm(bool layer_norm, bool batch_norm) {
  return layer_norm ? TrunkNorm::kLayer : batch_norm ? TrunkNorm::kBatch : TrunkNorm::kNone;
}

ActorImpl::ActorImpl(int state, int action, double b, const LearnerConfig& c) : bound(b) {
  trunk = register_module("trunk", MlpTrunk(state, *parseWidths(c.hidden), trunkNorm(c.actorLayerNorm(), c.batch_norm), c.activation == "crelu"));
  head = register_module("head", torch::nn::Linear(trunk->outputWidth(), action));
  // Small final weights so the initial policy acts near zero (DDPG's +-3e-3 initialisation).
  torch::NoGradGuard ng;
  head->weight.uniform_(-3e-3, 3e-3);
  head->bias.uniform_(-3e-3, 3e-3);
}

torch::Tensor ActorImpl::preActivation(torch::Tensor s) { return head->forward(trunk->forward(s)); }
torch::Tensor ActorImpl::forward(torch::Tensor s) { return torch::tanh(preActivation(s)) * bound; }

CriticImpl::CriticImpl(int state, int action, double bound, const LearnerConfig& c) : inv_bound(1.0 / bound) {
  trunk = register_module("trunk", MlpTrunk(state, *parseWidths(c.hidden), trunkNorm(c.criticLayerNorm(), c.batch_norm), c.activation == "crelu", 1, action));
  head = register_module("head", torch::nn::Linear(trunk->outputWidth(), 1));
  torch::NoGradGuard ng;
  head->weight.uniform_(-3e-3, 3e-3);
  head->bias.uniform_(-3e-3, 3e-3);
}

torch::Tensor CriticImpl::forward(torch::Tensor s, torch::Tensor a) { return head->forward(trunk->forward(s, a * inv_bound)); }

void softUpdate(torch::nn::Module& target, const torch::nn::Module& source, double tau) {
  torch::NoGradGuard ng;
  auto tp = target.named_parameters(), sp = source.named_parameters();
  for (auto& item : tp) item.value().mul_(1.0 - tau).add_(sp[item.key()], tau);
  auto tb = target.named_buffers(), sb = source.named_buffers();
  for (auto& item : tb) {
    if (!item.value().is_floating_point()) {
      item.value().copy_(sb[item.key()]);  // e.g. num_batches_tracked
      continue;
    }
    item.value().mul_(1.0 - tau).add_(sb[item.key()], tau);
  }
}

Agent::Agent(int state_size, int action_size, double action_bound, LearnerConfig config)
    : state_size_(state_size), action_size_(action_size), bound_(action_bound), config_(std::move(config)) {
  POISE_DEMAND(config_.validate().ok());
  // A residual actor reads the guarded layout (the agent is given sizes, not the env config).
  POISE_DEMAND(!residual() || state_size == ReachEnv::stateSizeFor(DlsBaselineConfig::kLayout, action_size));
  base_ = dlsBaseConfigFor("dls-guarded", config_.residual_speed, config_.residual_ramp_steps, config_.residual_limit_gain,
                           config_.residual_ramp_on == "sum");
  torch::manual_seed(config_.seed);
  // A residual actor's correction is bounded to residual_scale of the action bound.
  const double actor_bound = residual() ? bound_ * config_.residual_scale : bound_;
  actor_ = Actor(state_size, action_size, actor_bound, config_);
  actor_target_ = Actor(state_size, action_size, actor_bound, config_);
  critic1_ = Critic(state_size, action_size, bound_, config_);
  critic1_target_ = Critic(state_size, action_size, bound_, config_);
  softUpdate(*actor_target_, *actor_, 1.0);
  softUpdate(*critic1_target_, *critic1_, 1.0);
  std::vector<torch::Tensor> critic_params = critic1_->parameters();
  if (config_.twin_critics) {
    critic2_ = Critic(state_size, action_size, bound_, config_);
    critic2_target_ = Critic(state_size, action_size, bound_, config_);
    softUpdate(*critic2_target_, *critic2_, 1.0);
    for (auto& p : critic2_->parameters()) critic_params.push_back(p);
  }
  actor_target_->eval();
  critic1_target_->eval();
  if (critic2_target_) critic2_target_->eval();
  state_mean_ = torch::zeros({state_size}, torch::kFloat64);
  state_m2_ = torch::zeros({state_size}, torch::kFloat64);
  actor_opt_ = std::make_unique<torch::optim::Adam>(actor_->parameters(), torch::optim::AdamOptions(config_.actor_lr));
  critic_opt_ = std::make_unique<torch::optim::Adam>(
      critic_params, torch::optim::AdamOptions(config_.critic_lr).weight_decay(config_.critic_weight_decay));
}

void Agent::setValueRange(double q_min, double q_max) {
  POISE_DEMAND(q_min < q_max);
  q_min_ = q_min;
  q_max_ = q_max;
}

constexpr double kStateVarFloor = 1e-4;  // constant entries (e.g. a fixed goal) must not blow up

void Agent::observeStates(const torch::Tensor& s) {
  const torch::Tensor x = s.to(torch::kFloat64);
  const double n = static_cast<double>(x.size(0));
  const torch::Tensor mean = x.mean(0), m2 = (x - mean).pow(2).sum(0);
  const torch::Tensor delta = mean - state_mean_;
  const double total = state_count_ + n;
  state_mean_ = state_mean_ + delta * (n / total);
  state_m2_ = state_m2_ + m2 + delta.pow(2) * (state_count_ * n / total);
  state_count_ = total;
}

torch::Tensor Agent::normalize(const torch::Tensor& s) const {
  if (!config_.normalize_states || state_count_ < 2) return s;
  const torch::Tensor var = state_m2_ / state_count_;
  const torch::Tensor z = (s - state_mean_.to(torch::kFloat32)) / (var + kStateVarFloor).sqrt().to(torch::kFloat32);
  return config_.state_clip > 0 ? z.clamp(-config_.state_clip, config_.state_clip) : z;
}

Agent::BaseActions Agent::baseActions(const float* states, int64_t rows) const {
  BaseActions base{torch::empty({rows, action_size_}, torch::kFloat32), torch::full({rows, 1}, static_cast<float>(bound_)),
                   torch::ones({rows, 1}, torch::kFloat32)};
  float* out = base.action.data_ptr<float>();
  float* clip = base.clip.data_ptr<float>();
  float* scale = base.scale.data_ptr<float>();
  const bool to_ramp = config_.residual_clip == "ramp", ramped = config_.residual_correction == "ramped";
  for (int64_t r = 0; r < rows; ++r) {
    const float* state = states + r * state_size_;
    dlsBaseAction(state, action_size_, bound_, base_, out + r * action_size_);
    const double cap = dlsRampCap(state, action_size_, bound_, base_);
    if (to_ramp) clip[r] = static_cast<float>(cap);
    if (ramped) scale[r] = static_cast<float>(cap / (base_.speed * bound_));
  }
  return base;
}

torch::Tensor Agent::withBase(const torch::Tensor& correction, const BaseActions& base) const {
  if (!base.action.defined()) return correction;
  return torch::min(torch::max(base.action + base.scale * correction, -base.clip), base.clip);
}

UpdateMetrics Agent::update(const SampleBatch& b) {
  const int64_t B = b.size;
  POISE_DEMAND(B >= 2);
  const auto f32 = torch::TensorOptions().dtype(torch::kFloat32);
  auto blob = [&](const std::vector<float>& v, int64_t cols) { return torch::from_blob(const_cast<float*>(v.data()), {B, cols}, f32); };
  const torch::Tensor s_raw = blob(b.state, state_size_), a = blob(b.action, action_size_), r = blob(b.reward, 1),
                      s2_raw = blob(b.next_state, state_size_), done = blob(b.terminal, 1), w = blob(b.weight, 1);
  if (config_.normalize_states) observeStates(s_raw);
  const torch::Tensor s = normalize(s_raw), s2 = normalize(s2_raw);
  // Residual: the actors' base actions for both states (undefined tensors otherwise).
  const BaseActions base = residual() ? baseActions(b.state.data(), B) : BaseActions{};
  const BaseActions base2 = residual() ? baseActions(b.next_state.data(), B) : BaseActions{};
  torch::Tensor y;
  int64_t out_of_range = 0;
  {
    torch::NoGradGuard ng;
    torch::Tensor a2 = withBase(actor_target_->forward(s2), base2);
    if (config_.target_noise > 0) {
      const double clip = config_.target_noise_clip * bound_;
      a2 = (a2 + (torch::randn_like(a2) * (config_.target_noise * bound_)).clamp(-clip, clip)).clamp(-bound_, bound_);
    }
    torch::Tensor q_next = critic1_target_->forward(s2, a2);
    if (config_.twin_critics) q_next = torch::min(q_next, critic2_target_->forward(s2, a2));
    y = r + config_.gamma * (1.0 - done) * q_next;  // paper Eq. (5) target
    out_of_range = ((y < q_min_) | (y > q_max_)).sum().item<int64_t>();
    if (config_.target_clip) y = y.clamp(q_min_, q_max_);
  }
  const torch::Tensor q1 = critic1_->forward(s, a);
  const torch::Tensor td1 = y - q1;
  torch::Tensor critic_loss = (w * td1.pow(2)).mean();
  if (config_.twin_critics) critic_loss = critic_loss + (w * (y - critic2_->forward(s, a)).pow(2)).mean();
  critic_opt_->zero_grad();
  critic_loss.backward();
  if (config_.critic_grad_clip > 0) {
    torch::nn::utils::clip_grad_norm_(critic1_->parameters(), config_.critic_grad_clip);
    if (critic2_) torch::nn::utils::clip_grad_norm_(critic2_->parameters(), config_.critic_grad_clip);
  }
  critic_opt_->step();

  UpdateMetrics m;
  m.critic_loss = critic_loss.item<double>();
  m.mean_q = q1.mean().item<double>();
  m.targets_out_of_range = static_cast<int>(out_of_range);
  {
    const torch::Tensor q = q1.detach().contiguous();
    m.q_values.assign(q.data_ptr<float>(), q.data_ptr<float>() + B);
  }
  ++updates_;
  if (updates_ % config_.policy_delay == 0) {
    if (updates_ > static_cast<uint64_t>(config_.actor_burn_in)) {
      // Paper Eq. (6): follow dQ/da through the actor, i.e. minimise -Q(s, mu(s)).
      const torch::Tensor pre = actor_->preActivation(s);
      const torch::Tensor correction = torch::tanh(pre) * actor_->bound;
      const torch::Tensor pi = withBase(correction, base);
      const torch::Tensor q_pi = critic1_->forward(s, pi);
      torch::Tensor actor_loss = config_.actor_q_normalize ? -q_pi.mean() / q_pi.detach().abs().mean().clamp_min(1e-6) : -q_pi.mean();
      // On the correction: a residual actor is kept near its base, a plain one off the box's corners.
      if (config_.action_l2 > 0) actor_loss = actor_loss + config_.action_l2 * (correction / bound_).pow(2).mean();
      // On the pre-activation: its gradient does not vanish where tanh saturates, so it pulls a
      // bang-bang actor back from the bound that action_l2 barely moves.
      if (config_.preact_l2 > 0) actor_loss = actor_loss + config_.preact_l2 * pre.pow(2).mean();
      actor_opt_->zero_grad();
      // The critic is only the path to dQ/da here: skipping its weight gradients saves about a
      // tenth of an update's multiply-adds, and they were discarded anyway (the critic's own
      // step zeroes them first).
      actor_loss.backward({}, /*retain_graph=*/false, /*create_graph=*/false, actor_->parameters());
      actor_opt_->step();
      m.actor_loss = actor_loss.item<double>();
      m.actor_updated = true;
      m.actions_near_bound = static_cast<int>((pi.detach().abs() >= 0.95 * bound_).sum().item<int64_t>());
      m.actions_counted = static_cast<int>(pi.numel());
    }
    softUpdate(*actor_target_, *actor_, config_.tau);  // paper Eq. (7)
    softUpdate(*critic1_target_, *critic1_, config_.tau);
    if (critic2_) softUpdate(*critic2_target_, *critic2_, config_.tau);
  }
  const torch::Tensor td = td1.detach().abs().contiguous();
  m.td_errors.assign(td.data_ptr<float>(), td.data_ptr<float>() + B);
  return m;
}

torch::Tensor Agent::act(const torch::Tensor& states) {
  torch::NoGradGuard ng;
  actor_->eval();
  BaseActions base;
  if (residual()) {
    const torch::Tensor raw = states.to(torch::kFloat32).contiguous();
    base = baseActions(raw.data_ptr<float>(), raw.size(0));
  }
  torch::Tensor a = withBase(actor_->forward(normalize(states)), base);
  actor_->train();
  return a;
}

Policy Agent::exportPolicy(PolicyMeta meta) const {
  meta.state_size = state_size_;
  meta.action_size = action_size_;
  meta.action_bound = bound_;
  if (residual()) {
    meta.residual = config_.residual;
    meta.residual_speed = config_.residual_speed;
    meta.residual_ramp_steps = config_.residual_ramp_steps;
    meta.residual_limit_gain = config_.residual_limit_gain;
    meta.residual_ramp_on_sum = config_.residual_ramp_on == "sum";
    meta.residual_clip_to_ramp = config_.residual_clip == "ramp";
    meta.residual_correction_ramped = config_.residual_correction == "ramped";
  }
  std::vector<Layer> layers;
  if (config_.normalize_states && state_count_ >= 2) {
    // The state normaliser as an inference-form batch norm: (x - mean) / sqrt(var + floor).
    Layer n;
    n.kind = LayerKind::kBatchNorm;
    n.mean = toEigen(state_mean_).col(0);
    n.var = toEigen(state_m2_ / state_count_).col(0);
    n.gamma = Eigen::VectorXd::Ones(state_size_);
    n.beta = Eigen::VectorXd::Zero(state_size_);
    n.eps = kStateVarFloor;
    layers.push_back(n);
    if (config_.state_clip > 0) layers.push_back(Layer::clampTo(config_.state_clip));
  }
  const MlpTrunkImpl& trunk = *actor_->trunk;
  for (size_t i = 0; i < trunk.linears->size(); ++i) {
    const auto* lin = trunk.linears->ptr(i)->as<torch::nn::Linear>();
    Layer L;
    L.kind = LayerKind::kLinear;
    L.weight = toEigen(lin->weight);
    L.bias = toEigen(lin->bias).col(0);
    layers.push_back(L);
    if (i < trunk.norms->size()) {
      const auto* bn = trunk.norms->ptr(i)->as<torch::nn::BatchNorm1d>();
      Layer N;
      N.kind = LayerKind::kBatchNorm;
      N.mean = toEigen(bn->running_mean).col(0);
      N.var = toEigen(bn->running_var).col(0);
      N.gamma = toEigen(bn->weight).col(0);
      N.beta = toEigen(bn->bias).col(0);
      N.eps = bn->options.eps();
      layers.push_back(N);
    }
    if (i < trunk.layer_norms->size()) {
      const auto* ln = trunk.layer_norms->ptr(i)->as<torch::nn::LayerNorm>();
      layers.push_back(Layer::layerNorm(toEigen(ln->weight).col(0), toEigen(ln->bias).col(0), ln->options.eps()));
    }
    Layer act;
    act.kind = trunk.crelu ? LayerKind::kCReLU : LayerKind::kReLU;
    layers.push_back(act);
  }
  Layer head;
  head.kind = LayerKind::kLinear;
  head.weight = toEigen(actor_->head->weight);
  head.bias = toEigen(actor_->head->bias).col(0);
  layers.push_back(head);
  Layer tanh_layer;
  tanh_layer.kind = LayerKind::kTanh;
  layers.push_back(tanh_layer);
  Layer scale;
  scale.kind = LayerKind::kScale;
  scale.scale = Eigen::VectorXd::Constant(action_size_, actor_->bound);
  layers.push_back(scale);
  auto p = Policy::fromLayers(meta, std::move(layers));
  POISE_DEMAND(p.ok());
  return std::move(p).value();
}

std::vector<std::pair<std::string, torch::nn::Module*>> Agent::namedNetworks() const {
  std::vector<std::pair<std::string, torch::nn::Module*>> out = {
      {"actor", actor_.ptr().get()}, {"actor_target", actor_target_.ptr().get()},
      {"critic1", critic1_.ptr().get()}, {"critic1_target", critic1_target_.ptr().get()}};
  if (critic2_) {
    out.push_back({"critic2", critic2_.ptr().get()});
    out.push_back({"critic2_target", critic2_target_.ptr().get()});
  }
  return out;
}

Status Agent::saveCheckpoint(const std::string& path, const std::string& extra_state) const {
  torch::serialize::OutputArchive archive;
  for (const auto& [key, module] : namedNetworks()) {
    torch::serialize::OutputArchive a;
    module->save(a);
    archive.write(key, a);
  }
  torch::serialize::OutputArchive ao, co;
  actor_opt_->save(ao);
  critic_opt_->save(co);
  archive.write("actor_opt", ao);
  archive.write("critic_opt", co);
  archive.write("updates", torch::tensor(static_cast<int64_t>(updates_)));
  archive.write("shape", torch::tensor({static_cast<int64_t>(state_size_), static_cast<int64_t>(action_size_), static_cast<int64_t>(config_.twin_critics)}));
  archive.write("torch_rng", at::detail::getDefaultCPUGenerator().get_state());
  archive.write("state_mean", state_mean_);
  archive.write("state_m2", state_m2_);
  archive.write("state_count", torch::tensor(state_count_, torch::kFloat64));
  archive.write("extra", c10::IValue(extra_state));
  std::ostringstream out;
  archive.save_to(out);
  return writeFileAtomically(path, sealWithChecksum(out.str(), kCheckpointTag));
}

Result<std::string> Agent::loadCheckpoint(const std::string& path) {
  auto bytes = readWholeFile(path);
  if (!bytes.ok()) return bytes.status();
  auto payload = openSealed(*bytes, kCheckpointTag, path);
  if (!payload.ok()) return payload.status();
  try {
    std::istringstream in(*payload);
    torch::serialize::InputArchive archive;
    archive.load_from(in);
    torch::Tensor shape;
    archive.read("shape", shape);
    if (shape[0].item<int64_t>() != state_size_ || shape[1].item<int64_t>() != action_size_ ||
        shape[2].item<int64_t>() != static_cast<int64_t>(config_.twin_critics))
      return invalidArgument(path + ": shape: checkpoint is for state " + std::to_string(shape[0].item<int64_t>()) + ", action " +
                             std::to_string(shape[1].item<int64_t>()) + ", twin " + std::to_string(shape[2].item<int64_t>()) +
                             "; this learner has state " + std::to_string(state_size_) + ", action " + std::to_string(action_size_));
    for (const auto& [key, module] : namedNetworks()) {
      torch::serialize::InputArchive a;
      archive.read(key, a);
      module->load(a);
    }
    torch::serialize::InputArchive ao, co;
    archive.read("actor_opt", ao);
    archive.read("critic_opt", co);
    actor_opt_->load(ao);
    critic_opt_->load(co);
    torch::Tensor updates, rng;
    archive.read("updates", updates);
    updates_ = static_cast<uint64_t>(updates.item<int64_t>());
    archive.read("torch_rng", rng);
    at::Generator gen = at::detail::getDefaultCPUGenerator();
    gen.set_state(rng);
    torch::Tensor count;
    archive.read("state_mean", state_mean_);
    archive.read("state_m2", state_m2_);
    archive.read("state_count", count);
    state_count_ = count.item<double>();
    c10::IValue extra;
    archive.read("extra", extra);
    return extra.toStringRef();
  } catch (const c10::Error& e) {
    return dataLoss(path + ": not a valid checkpoint: " + std::string(e.what_without_backtrace()).substr(0, 200));
  }
}

std::string loadedBlas() {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  bool reference = false;
  while (std::getline(maps, line)) {
    if (line.find("openblas") != std::string::npos) return "openblas";
    if (line.find("/libblas.so") != std::string::npos || line.find("blas/libblas") != std::string::npos) reference = true;
  }
  return reference ? "reference" : "unknown";
}

void tuneMallocForTraining() {
  mallopt(M_MMAP_THRESHOLD, 256 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
}

}  // namespace poise
