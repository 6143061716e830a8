#include "actor/actor_process.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <functional>
#include <random>
#include <nlohmann/json.hpp>

#include "actor/policy_wire.h"
#include "common/atomic_file.h"
#include "proto/heartbeat.h"

namespace poise {
namespace {

using Clock = std::chrono::steady_clock;


// Distinct, deterministic seeds per actor and environment (splitmix64 of the triple).
uint64_t mixSeed(uint64_t seed, uint64_t actor, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + actor * 0xBF58476D1CE4E5B9ull + index * 0x94D049BB133111EBull + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace

uint32_t autoActorId(const std::string& origin) {
  const uint64_t h = fnv1a64(origin.data(), origin.size());
  return static_cast<uint32_t>(h ^ (h >> 32)) | 0x80000000u;
}

std::string makeActorOrigin() {
  char host[256] = "unknown-host";
  ::gethostname(host, sizeof host - 1);
  std::random_device rd;
  const uint64_t r = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  char tail[64];
  std::snprintf(tail, sizeof tail, ":%d@%lld#%016llx", static_cast<int>(::getpid()), static_cast<long long>(unixTimeMs()),
                static_cast<unsigned long long>(r));
  return host + std::string(tail);
}

Status ActorConfig::validate() const {
  if (envs < 1 || envs > 4096) return invalidArgument("actor.envs: must be in [1, 4096]");
  if (batch < 1 || batch > static_cast<int>(wire::kMaxBatchRows)) return invalidArgument("actor.batch: must be in [1, 65536]");
  if (domain_id > 232) return invalidArgument("actor.domain: must be in [0, 232]");
  if (!(stats_every_s > 0)) return invalidArgument("actor.stats_every_s: must be > 0");
  if (max_steps_per_s < 0) return invalidArgument("actor.max_steps_per_s: must be >= 0");
  if (!(claim_window_s >= 0 && claim_window_s <= 60)) return invalidArgument("actor.claim_window_s: must be in [0, 60]");
  if (retain_rows < batch) return invalidArgument("actor.retain_rows: must be >= actor.batch (" + std::to_string(batch) + ")");
  return Status::Ok();
}

Result<std::unique_ptr<ActorProcess>> ActorProcess::create(RobotModelPtr model, EnvConfig env, NoiseConfig noise, ActorConfig config) {
  POISE_RETURN_IF_ERROR(config.validate());
  POISE_RETURN_IF_ERROR(noise.validate());
  POISE_RETURN_IF_ERROR(env.validate());
  if (config.origin.empty()) config.origin = makeActorOrigin();
  if (config.id == 0) config.id = autoActorId(config.origin);
  std::unique_ptr<ActorProcess> a(new ActorProcess());
  a->started_unix_ms_ = unixTimeMs();
  a->incarnation_ = fnv1a64(config.origin.data(), config.origin.size());  // the origin holds 64 random bits
  a->model_ = model;
  a->env_config_ = env;
  a->config_ = config;
  for (int i = 0; i < config.envs; ++i) {
    EnvConfig ec = env;
    ec.seed = mixSeed(config.seed, config.id, static_cast<uint64_t>(i));
    auto e = ReachEnv::create(model, ec);
    if (!e.ok()) return e.status();
    a->envs_.push_back(std::move(e).value());
  }
  a->state_size_ = a->envs_[0].stateSize();
  a->action_size_ = a->envs_[0].actionSize();
  a->fingerprint_ = wire::wireFingerprint(model->fingerprint, env.state, a->state_size_, a->action_size_);
  a->noise_ = std::make_unique<GaussianExploration>(noise, mixSeed(config.seed, config.id, 1u << 20));
  a->random_actions_.seed(mixSeed(config.seed, config.id, 1u << 21));
  a->rows_ = wire::TransitionRows(ReplayDims{a->state_size_, a->action_size_, 3});
  a->env_episode_.assign(config.envs, 0);
  if (!config.policy_path.empty()) {
    auto p = loadPolicy(config.policy_path, model->fingerprint, a->state_size_);
    if (!p.ok()) return p.status();
    if (p->actionSize() != a->action_size_)
      return invalidArgument(config.policy_path + ": action_size " + std::to_string(p->actionSize()) + " but the robot has " +
                             std::to_string(a->action_size_) + " actuated joints");
    a->policy_version_ = p->meta().version;
    a->policy_ = std::make_shared<const Policy>(std::move(p).value());
  }
  return a;
}

ActorProcess::~ActorProcess() { stop(); }

Status ActorProcess::start() {
  if (started_.exchange(true)) return Status(StatusCode::kFailedPrecondition, "ActorProcess: already started");
  auto participant = dds::Participant::create(config_.domain_id, config_.network);
  if (!participant.ok()) return participant.status();
  participant_ = std::move(participant).value();
  auto tw = dds::Writer::create<poise_wire_TransitionBatch>(*participant_);
  if (!tw.ok()) return tw.status();
  transitions_writer_ = std::move(tw).value();
  auto hb = dds::Writer::create<poise_wire_Heartbeat>(*participant_);
  if (!hb.ok()) return hb.status();
  heartbeat_writer_ = std::move(hb).value();
  // Its own heartbeats share the instance (role, id) with a duplicate's: skip them, keep a few.
  auto hr = dds::Reader::create<poise_wire_Heartbeat>(*participant_, dds::ReaderOptions{true, 8});
  if (!hr.ok()) return hr.status();
  heartbeat_reader_ = std::move(hr).value();
  // Claim the id before anything is published: announce this actor, then listen for others.
  writeStats();
  POISE_RETURN_IF_ERROR(checkClaims(std::chrono::milliseconds(static_cast<int64_t>(config_.claim_window_s * 1000)), true));
  auto wr = dds::Reader::create<poise_wire_PolicyWeights>(*participant_);
  if (!wr.ok()) return wr.status();
  weights_reader_ = std::move(wr).value();
  auto fr = dds::Reader::create<poise_wire_FlowControl>(*participant_);
  if (!fr.ok()) return fr.status();
  flow_reader_ = std::move(fr).value();
  for (size_t i = 0; i < envs_.size(); ++i) {
    POISE_RETURN_IF_ERROR(envs_[i].reset().withContext("env " + std::to_string(i) + " reset"));
    env_episode_[i] = episodes_started_++;
  }
  started_at_ = last_stats_at_ = Clock::now();
  act_thread_ = std::thread([this] { actLoop(); });
  weights_thread_ = std::thread([this] { weightsLoop(); });
  stats_thread_ = std::thread([this] { statsLoop(); });
  return Status::Ok();
}

void ActorProcess::stop() {
  if (!started_.load() || stopped_.exchange(true)) return;
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (weights_reader_) weights_reader_->cancel();
  if (flow_reader_) flow_reader_->cancel();
  for (std::thread* t : {&act_thread_, &weights_thread_, &stats_thread_})
    if (t->joinable()) t->join();
  if (transitions_writer_) {
    if (!failed_.load() && flow_reader_) {  // flow_reader_ is null when start() failed early
      pollFlow(std::chrono::milliseconds(0));
      const Status resent = resendRequested();
      if (!resent.ok()) std::fprintf(stderr, "[poise-actor %u] re-send at stop: %s\n", config_.id, resent.message().c_str());
    }
    if (rows_.count > 0 && !failed_.load()) {
      const Status st = publishBatch();
      if (!st.ok()) std::fprintf(stderr, "[poise-actor %u] last batch not sent: %s\n", config_.id, st.message().c_str());
    }
    const Status acks = transitions_writer_->waitForAcks(std::chrono::seconds(2));
    if (!acks.ok()) std::fprintf(stderr, "[poise-actor %u] %s\n", config_.id, acks.message().c_str());
  }
  writeStats();
  weights_reader_.reset();
  flow_reader_.reset();
  heartbeat_reader_.reset();
  heartbeat_writer_.reset();
  transitions_writer_.reset();
  participant_.reset();
}

std::shared_ptr<const Policy> ActorProcess::currentPolicy() const {
  std::lock_guard<std::mutex> lock(policy_mutex_);
  return policy_;
}

double ActorProcess::noiseClock() const {
  // The replay's count covers every actor (and a resumed run), like the in-process trainer's
  // step counter; the own count is the fallback before any flow-control message.
  return static_cast<double>(std::max(replay_inserted_, steps_.load(std::memory_order_relaxed)));
}

void ActorProcess::pollFlow(std::chrono::milliseconds wait) {
  const std::function<void(const poise_wire_FlowControl&)> on_flow = [this](const poise_wire_FlowControl& m) {
    auto f = wire::flowFromWire(m, fingerprint_);
    if (!f.ok()) {
      // Another robot's (or layout's) replay: not ours to obey, but worth saying while none of ours is heard.
      if (m.fingerprint != fingerprint_) {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++foreign_replays_[m.fingerprint];
      }
      return;
    }
    heard_replay_ = true;
    admitted_ = f->admit;
    last_flow_at_ = Clock::now();
    replay_inserted_ = f->inserted;
    const int mine = f->findStream(config_.id, incarnation_);
    if (f->replay_instance != replay_instance_) {
      // A new replay (restarted from its snapshot): re-send what it does not hold.
      const bool first = replay_instance_ == 0;
      replay_instance_ = f->replay_instance;
      handled_nacks_ = 0;
      if (!first || !kept_.empty()) {
        rewind_pending_ = true;
        rewind_to_ = mine >= 0 ? f->stream_expected[mine] : (kept_.empty() ? sequence_number_ : kept_.front().sequence_number);
      }
    }
    if (mine < 0) return;
    // Durable batches are on the replay's disk: forget them.
    const uint64_t durable = f->stream_durable[mine];
    while (!kept_.empty() && kept_.front().sequence_number < durable) {
      kept_rows_ -= static_cast<uint64_t>(kept_.front().rows.count);
      kept_.pop_front();
    }
    if (f->stream_nacks[mine] > handled_nacks_) {
      handled_nacks_ = f->stream_nacks[mine];
      rewind_pending_ = true;
      rewind_to_ = f->stream_expected[mine];
    }
  };
  (void)flow_reader_->takeEach<poise_wire_FlowControl>(wait, 8, on_flow);
  std::lock_guard<std::mutex> lock(stats_mutex_);
  retained_batches_ = kept_.size();
  retained_transitions_ = kept_rows_;
}

std::string ActorProcess::waitingFor() const {
  if (!heard_replay_ || Clock::now() - last_flow_at_ > std::chrono::seconds(2)) return "replay";
  if (!admitted_) return "admit";
  if (transitions_writer_->matchedReaders() == 0) return "match";
  return "";
}

void ActorProcess::awaitAdmission() {
  pollFlow(std::chrono::milliseconds(0));
  std::string why = waitingFor();
  if (why.empty() || stopping_.load()) return;
  const auto t0 = Clock::now();
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++flow_waits_;
    holding_ = true;
    held_since_ = t0;
    waiting_for_ = why;
  }
  auto next_log = t0 + std::chrono::seconds(10);
  while (!why.empty() && !stopping_.load()) {
    pollFlow(std::chrono::milliseconds(50));
    why = waitingFor();
    if (why == "replay" && Clock::now() >= next_log) {
      std::string foreign;
      {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        for (const auto& [fp, n] : foreign_replays_) foreign += (foreign.empty() ? "" : ", ") + fingerprintHex(fp);
      }
      std::fprintf(stderr, "[poise-actor %u] holding for %.0f s: no replay of fingerprint 0x%016llx on domain %u%s\n", config_.id,
                   std::chrono::duration<double>(Clock::now() - t0).count(), static_cast<unsigned long long>(fingerprint_),
                   config_.domain_id,
                   foreign.empty() ? "" : ("; heard only replays of other robots or state layouts (" + foreign + "), which refuse this actor").c_str());
      next_log += std::chrono::seconds(10);
    }
  }
  std::lock_guard<std::mutex> lock(stats_mutex_);
  holding_ = false;
  waiting_for_.clear();
  flow_wait_s_ += std::chrono::duration<double>(Clock::now() - t0).count();
}

Status ActorProcess::writeBatch(const wire::TransitionRows& rows, uint64_t sequence_number) {
  poise_wire_TransitionBatch msg;
  const wire::StreamPosition position{config_.id, incarnation_, sequence_number,
                                      kept_.empty() ? sequence_number : std::min(sequence_number, kept_.front().sequence_number)};
  wire::transitionsToWire(rows, position, fingerprint_, &msg);
  for (;;) {
    const Status st = transitions_writer_->write(&msg);
    if (st.ok()) return st;
    if (st.code() != StatusCode::kDeadlineExceeded) return st;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      ++write_timeouts_;
    }
    if (stopping_.load()) return st;  // stopping: give up after one timeout (stop() tries once more)
  }
}

Status ActorProcess::resendRequested() {
  if (!rewind_pending_) return Status::Ok();
  rewind_pending_ = false;
  uint64_t batches = 0, rows = 0;
  for (const KeptBatch& b : kept_) {
    if (b.sequence_number < rewind_to_) continue;
    POISE_RETURN_IF_ERROR(writeBatch(b.rows, b.sequence_number));
    ++batches;
    rows += static_cast<uint64_t>(b.rows.count);
  }
  if (batches > 0)
    std::fprintf(stderr, "[poise-actor %u] the replay asked for batches from %llu: re-sent %llu batches (%llu transitions)\n", config_.id,
                 static_cast<unsigned long long>(rewind_to_), static_cast<unsigned long long>(batches),
                 static_cast<unsigned long long>(rows));
  std::lock_guard<std::mutex> lock(stats_mutex_);
  resent_batches_ += batches;
  resent_transitions_ += rows;
  return Status::Ok();
}

Status ActorProcess::publishBatch() {
  POISE_RETURN_IF_ERROR(resendRequested());
  const bool matched = transitions_writer_->matchedReaders() > 0;
  POISE_RETURN_IF_ERROR(writeBatch(rows_, sequence_number_));
  // Kept until durable; past retain_rows the oldest go (lost only if the replay dies before its next snapshot).
  uint64_t dropped = 0;
  while (!kept_.empty() && kept_rows_ + static_cast<uint64_t>(rows_.count) > static_cast<uint64_t>(config_.retain_rows)) {
    dropped += static_cast<uint64_t>(kept_.front().rows.count);
    kept_rows_ -= static_cast<uint64_t>(kept_.front().rows.count);
    kept_.pop_front();
  }
  const int count = rows_.count;
  kept_rows_ += static_cast<uint64_t>(count);
  kept_.push_back({sequence_number_, std::move(rows_)});
  rows_ = wire::TransitionRows(ReplayDims{state_size_, action_size_, 3});
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++sequence_number_;
  ++published_batches_;
  published_transitions_ += static_cast<uint64_t>(count);
  retention_dropped_ += dropped;
  retained_batches_ = kept_.size();
  retained_transitions_ = kept_rows_;
  counterfactuals_published_ = counterfactuals_;  // every counterfactual so far was in this or an earlier batch
  if (!matched) {
    ++unmatched_batches_;
    unmatched_transitions_ += static_cast<uint64_t>(count);
  }
  return Status::Ok();
}

void ActorProcess::actLoop() {
  const int S = state_size_, A = action_size_;
  const double bound = envs_[0].actionBound();
  Eigen::VectorXd state(S), action(A), raw_action(A);
  std::vector<float> s(S), s2(S), act(A), achieved(3);
  Policy::Workspace ws;
  std::vector<SafetyShield> shields(envs_.size());  // one per environment: each keeps its own stopping plan
  // The unchanged action's outcome as a row of its own: a one-step episode with its own key
  // (top bit set), so hindsight relabeling never mixes it into the real episode.
  std::vector<float> cs(S), cs2(S), ca(A), cg(3);  // its rows, reused: this runs on the acting thread's hot path
  auto appendCounterfactual = [&](const Eigen::VectorXd& st, const Eigen::VectorXd& a, const ShieldRawOutcome& raw, uint64_t v) {
    for (int k = 0; k < S; ++k) cs[k] = static_cast<float>(st[k]), cs2[k] = static_cast<float>(raw.next_state[k]);
    for (int k = 0; k < A; ++k) ca[k] = static_cast<float>(a[k]);
    for (int k = 0; k < 3; ++k) cg[k] = static_cast<float>(raw.p_W_hand[k]);
    const TransitionView tv{cs.data(), ca.data(), static_cast<float>(raw.result.reward), cs2.data(), raw.result.done, cg.data(),
                            raw.result.stable && raw.result.collision_free, config_.id, (uint64_t{1} << 63) | counterfactuals_++, 1u, v};
    rows_.append(tv);
  };
  const auto pace = config_.max_steps_per_s > 0
                        ? std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(envs_.size() / config_.max_steps_per_s))
                        : Clock::duration::zero();
  auto next_round = Clock::now();
  while (!stopping_.load()) {
    const std::shared_ptr<const Policy> policy = currentPolicy();
    const uint64_t version = policy ? policy->meta().version : 0;
    for (size_t i = 0; i < envs_.size() && !stopping_.load(); ++i) {
      ReachEnv& env = envs_[i];
      state = env.state();
      const double t = noiseClock();
      if (policy) {
        policy->act(state, action, ws);
        noise_->perturb(action, bound, t);
      } else {
        for (int a = 0; a < A; ++a) action[a] = random_actions_.uniform(-bound, bound);
      }
      if (config_.shield) {
        for (int a = 0; a < A; ++a) action[a] = std::clamp(action[a], -bound, bound);  // the shield scales what the env would take
        raw_action = action;
        shields[i].filter(env, action);
        if (const ShieldRawOutcome* raw = shields[i].rawOutcome()) appendCounterfactual(state, raw_action, *raw, version);
      }
      const StepResult r = env.step(action);
      for (int k = 0; k < S; ++k) {
        s[k] = static_cast<float>(state[k]);
        s2[k] = static_cast<float>(env.state()[k]);
      }
      for (int a = 0; a < A; ++a) act[a] = static_cast<float>(std::clamp(action[a], -bound, bound));
      const Eigen::Vector3d hand = env.handPosition();
      for (int k = 0; k < 3; ++k) achieved[k] = static_cast<float>(hand[k]);
      const TransitionView tv{s.data(), act.data(), static_cast<float>(r.reward), s2.data(), r.done, achieved.data(),
                              r.stable && r.collision_free, config_.id, env_episode_[i], static_cast<uint32_t>(env.steps()), version};
      rows_.append(tv);
      steps_.fetch_add(1, std::memory_order_relaxed);
      if (r.done || r.truncated) {
        const Status st = env.reset();
        if (!st.ok()) {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          error_ = st.message();
          failed_ = true;
          return;
        }
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++episodes_;
        env_episode_[i] = episodes_started_++;
      }
      if (rows_.count >= config_.batch) {
        awaitAdmission();
        const Status st = publishBatch();
        if (!st.ok() && st.code() == StatusCode::kDeadlineExceeded && stopping_.load()) return;
        if (!st.ok()) {
          std::fprintf(stderr, "[poise-actor %u] publish: %s\n", config_.id, st.message().c_str());
          std::lock_guard<std::mutex> lock(stats_mutex_);
          error_ = st.message();
          failed_ = true;
          return;
        }
      }
    }
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      sigma_ = noise_->sigma(noiseClock());
      policy_version_ = version;
    }
    if (pace != Clock::duration::zero()) {
      next_round += pace;
      const auto now = Clock::now();
      if (next_round < now - std::chrono::milliseconds(100)) next_round = now;  // no burst after a stall
      std::this_thread::sleep_until(next_round);  // pacing only (at most one round long), not a wait for data
    }
  }
}

void ActorProcess::onWeights(const poise_wire_PolicyWeights& msg) {
  auto p = wire::policyFromWire(msg, fingerprint_, model_->fingerprint, state_size_, action_size_);
  if (!p.ok()) {
    const std::string reason = wire::rejectionReason(p.status());
    uint64_t n;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      n = ++weights_rejected_[reason];
    }
    if (n <= 5 || n % 100 == 0)
      std::fprintf(stderr, "[poise-actor %u] rejected weights (%llu so far for %s): %s\n", config_.id, static_cast<unsigned long long>(n),
                   reason.c_str(), p.status().message().c_str());
    return;
  }
  auto next = std::make_shared<const Policy>(std::move(p).value());
  const uint64_t version = next->meta().version;
  {
    std::lock_guard<std::mutex> lock(policy_mutex_);
    if (policy_ && policy_->meta().version >= next->meta().version) return;  // stale or repeated
    policy_ = std::move(next);
  }
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++weights_received_;
  policy_version_ = version;  // in use from the acting thread's next step
}

void ActorProcess::weightsLoop() {
  const std::function<void(const poise_wire_PolicyWeights&)> handle = [this](const poise_wire_PolicyWeights& m) { onWeights(m); };
  while (!stopping_.load()) {
    auto n = weights_reader_->takeEach<poise_wire_PolicyWeights>(std::chrono::milliseconds(200), 4, handle);
    if (!n.ok()) {
      std::fprintf(stderr, "[poise-actor %u] weights: %s\n", config_.id, n.status().message().c_str());
      std::lock_guard<std::mutex> lock(stats_mutex_);
      error_ = n.status().message();
      failed_ = true;
      return;
    }
  }
}

void ActorProcess::statsLoop() {
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config_.stats_every_s));
  auto next = Clock::now() + period;
  auto next_log = config_.log_every_s > 0
                      ? Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config_.log_every_s))
                      : Clock::time_point::max();
  std::unique_lock<std::mutex> lock(wake_mutex_);
  while (!stopping_.load()) {
    if (wake_.wait_until(lock, std::min(next, next_log), [this] { return stopping_.load(); })) break;
    lock.unlock();
    const auto now = Clock::now();
    if (now >= next) {
      writeStats();
      (void)checkClaims(std::chrono::milliseconds(0), false);  // logs later claimants of this id
      next += period;
      if (next < now) next = now + period;
    }
    if (now >= next_log) {
      std::lock_guard<std::mutex> s(stats_mutex_);
      std::fprintf(stderr, "[poise-actor %u] steps %llu  %.0f steps/s  batches %llu  policy v%llu\n", config_.id,
                   static_cast<unsigned long long>(steps_.load()), steps_per_s_, static_cast<unsigned long long>(published_batches_),
                   static_cast<unsigned long long>(policy_version_));
      next_log = now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config_.log_every_s));
    }
    lock.lock();
  }
}

std::string ActorProcess::statsJson() const {
  nlohmann::json j;
  std::lock_guard<std::mutex> lock(stats_mutex_);
  j["id"] = config_.id;
  j["envs"] = config_.envs;
  j["steps"] = steps_.load();
  j["steps_per_s"] = steps_per_s_;
  j["episodes"] = episodes_;
  j["published_batches"] = published_batches_;
  j["published_transitions"] = published_transitions_;
  j["unmatched_batches"] = unmatched_batches_;
  j["unmatched_transitions"] = unmatched_transitions_;
  j["write_timeouts"] = write_timeouts_;
  j["flow_waits"] = flow_waits_;
  j["flow_wait_s"] = flow_wait_s_ + (holding_ ? std::chrono::duration<double>(Clock::now() - held_since_).count() : 0.0);
  j["holding"] = holding_;
  j["waiting_for"] = waiting_for_;
  {
    char inc[24];
    std::snprintf(inc, sizeof inc, "0x%016llx", static_cast<unsigned long long>(incarnation_));
    j["incarnation"] = inc;
  }
  j["retained_batches"] = retained_batches_;
  j["retained_transitions"] = retained_transitions_;
  j["resent_batches"] = resent_batches_;
  j["resent_transitions"] = resent_transitions_;
  j["retention_dropped_transitions"] = retention_dropped_;
  j["foreign_replays"] = nlohmann::json::object();
  for (const auto& [fp, n] : foreign_replays_) j["foreign_replays"][fingerprintHex(fp)] = n;
  j["policy_version"] = policy_version_;
  j["weights_received"] = weights_received_;
  j["weights_rejected"] = nlohmann::json::object();
  for (const auto& [reason, n] : weights_rejected_) j["weights_rejected"][reason] = n;
  j["sigma"] = sigma_;
  j["shield"] = config_.shield;
  j["counterfactual_transitions"] = counterfactuals_published_;
  j["fingerprint"] = fingerprintHex(fingerprint_);
  j["error"] = error_;
  j["uptime_s"] = std::chrono::duration<double>(Clock::now() - started_at_).count();
  j["origin"] = config_.origin;
  j["started_unix_ms"] = started_unix_ms_;
  return j.dump();
}

Status ActorProcess::checkClaims(std::chrono::milliseconds wait, bool claiming) {
  if (!heartbeat_reader_) return Status::Ok();
  Status conflict = Status::Ok();
  const auto deadline = Clock::now() + wait;
  const std::function<void(const poise_wire_Heartbeat&)> on_heartbeat = [&](const poise_wire_Heartbeat& m) {
    if (m.role == nullptr || std::string(m.role) != "actor" || m.id != config_.id) return;
    nlohmann::json j = nlohmann::json::parse(m.stats_json ? m.stats_json : "", nullptr, false);
    if (!j.is_object() || !j.contains("origin") || !j["origin"].is_string()) return;
    const std::string other = j["origin"].get<std::string>();
    if (other == config_.origin) return;  // this actor's own heartbeat
    const int64_t other_started = j.value("started_unix_ms", int64_t{0});
    const bool other_first = other_started < started_unix_ms_ || (other_started == started_unix_ms_ && other < config_.origin);
    if (claiming && other_first) {
      conflict = invalidArgument("actor.id " + std::to_string(config_.id) + ": already used by the actor " + other + "; this actor (" +
                                 config_.origin + ") stops. Give each actor its own --id, or leave --id out for an automatic one");
    } else if (!other_first && !claimants_logged_[other]) {
      claimants_logged_[other] = true;
      std::fprintf(stderr, "[poise-actor %u] the actor %s also claims id %u; it stops itself (this one, %s, came first)\n", config_.id,
                   other.c_str(), config_.id, config_.origin.c_str());
    }
  };
  do {
    const auto left = std::max(std::chrono::milliseconds(0),
                               std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()));
    auto n = heartbeat_reader_->takeEach<poise_wire_Heartbeat>(std::min(left, std::chrono::milliseconds(100)), 16, on_heartbeat);
    if (!n.ok()) return n.status();
    if (!conflict.ok()) return conflict;
  } while (Clock::now() < deadline);
  return Status::Ok();
}

void ActorProcess::writeStats() {
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    const auto now = Clock::now();
    const double dt = std::chrono::duration<double>(now - last_stats_at_).count();
    const uint64_t steps = steps_.load();
    if (dt > 0.05) {
      steps_per_s_ = static_cast<double>(steps - steps_at_last_stats_) / dt;
      steps_at_last_stats_ = steps;
      last_stats_at_ = now;
    }
  }
  const std::string json = statsJson();
  if (!config_.stats_path.empty()) {
    const Status st = writeFileAtomically(config_.stats_path, json + "\n");
    if (!st.ok()) std::fprintf(stderr, "[poise-actor %u] stats: %s\n", config_.id, st.message().c_str());
  }
  if (heartbeat_writer_) {
    uint64_t sequence_number;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      sequence_number = heartbeat_seq_++;
    }
    const Status st = publishHeartbeat(*heartbeat_writer_, "actor", config_.id, fingerprint_, sequence_number, json);
    if (!st.ok()) std::fprintf(stderr, "[poise-actor %u] heartbeat: %s\n", config_.id, st.message().c_str());
  }
}

}  // namespace poise
