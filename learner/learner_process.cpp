#include "learner/learner_process.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "actor/evaluation.h"

#include "actor/policy_wire.h"
#include "common/atomic_file.h"
#include "common/periodic.h"
#include "proto/heartbeat.h"
#include "learner/agent.h"
#include "learner/run_base.h"

namespace poise {
namespace {

using Clock = std::chrono::steady_clock;


}  // namespace

Status LearnerProcessConfig::validate() const {
  if (domain_id > 232) return invalidArgument("learner.domain: must be in [0, 232]");
  if (publish_every < 1) return invalidArgument("--publish-every: must be >= 1");
  if (checkpoint_every < 1) return invalidArgument("--checkpoint-every: must be >= 1");
  if (!std::isfinite(checkpoint_every_s)) return invalidArgument("--checkpoint-every-s: must be finite");
  if (prefetch < 2) return invalidArgument("--prefetch: must be >= 2");
  if (request_timeout_ms < 1) return invalidArgument("--request-timeout-ms: must be >= 1");
  if (max_minutes < 0) return invalidArgument("--minutes: must be >= 0");
  if (!(stats_every_s > 0)) return invalidArgument("--stats-every-s: must be > 0");
  if (out_dir.empty()) return invalidArgument("--out: must not be empty");
  return Status::Ok();
}

LearnerProcess::LearnerProcess() = default;

Result<std::unique_ptr<LearnerProcess>> LearnerProcess::create(TrainConfig train, LearnerProcessConfig config) {
  POISE_RETURN_IF_ERROR(train.validate());
  POISE_RETURN_IF_ERROR(config.validate());
  if (train.learner.batch_size < 1 || static_cast<uint32_t>(train.learner.batch_size) > wire::kMaxSampleRows)
    return invalidArgument("learner.batch_size: must be in 1.." + std::to_string(wire::kMaxSampleRows));
  auto model = loadRobotModel(train.robot.empty() ? defaultRobotConfigPath() : train.robot);
  if (!model.ok()) return model.status();
  auto env = ReachEnv::create(*model, train.env);
  if (!env.ok()) return env.status();
  std::unique_ptr<LearnerProcess> p(new LearnerProcess());
  const int S = env->stateSize(), A = env->actionSize();
  p->train_ = train;
  p->config_ = config;
  p->model_ = *model;
  p->dims_ = ReplayDims{S, A, 3};
  p->fingerprint_ = wire::wireFingerprint((*model)->fingerprint, train.env.state, S, A);
  tuneMallocForTraining();
  torch::set_num_threads(train.threads);
  if (loadedBlas() == "reference")
    std::fprintf(stderr, "[poise-learner] warning: LibTorch runs on the reference BLAS (13-19x slower); install libopenblas0-openmp\n");
  p->agent_ = std::make_unique<Agent>(S, A, env->actionBound(), train.learner);
  const ReachEnv::ValueRange range = ReachEnv::valueRange(**model, train.env, env->hand(), train.learner.gamma);
  p->agent_->setValueRange(range.q_min, range.q_max);
  p->diagnostics_ = CriticDiagnostics(train.learner.seed);
  if (!config.resume.empty()) {
    auto extra = p->agent_->loadCheckpoint(config.resume);
    if (!extra.ok()) {
      if (extra.status().code() == StatusCode::kNotFound || !std::filesystem::exists(config.resume))
        return extra.status().withContext("--resume");
      // Kept, never overwritten by this learner's first checkpoint.
      const std::string aside = config.resume + ".bad-" + std::to_string(unixTimeMs());
      std::error_code ec;
      std::filesystem::rename(config.resume, aside, ec);
      return Status(extra.status().code(), "--resume: " + extra.status().message() + "; the file is " +
                                               (ec ? "left in place (cannot rename it: " + ec.message() + ")" : "kept as " + aside));
    }
    p->resumed_from_ = config.resume;
    p->updates_ = p->weights_version_ = p->resumed_updates_ = p->agent_->updates();
  }
  p->meta_.robot_fingerprint = (*model)->fingerprint;
  p->meta_.state_layout = train.env.state;
  p->meta_.hand = train.env.hand;
  p->meta_.preset = train.preset;
  p->checkpoint_file_ = (std::filesystem::path(config.out_dir) / "checkpoint.bin").string();
  return p;
}

LearnerProcess::~LearnerProcess() { stop(); }

Status LearnerProcess::start() {
  if (started_.exchange(true)) return Status(StatusCode::kFailedPrecondition, "LearnerProcess: already started");
  started_at_ = rate_at_ = Clock::now();
  std::error_code ec;
  std::filesystem::create_directories(config_.out_dir, ec);
  if (ec) return invalidArgument("--out: cannot create '" + config_.out_dir + "': " + ec.message());
  auto participant = dds::Participant::create(config_.domain_id, config_.network);
  if (!participant.ok()) return participant.status();
  participant_ = std::move(participant).value();
  auto req = dds::Writer::create<poise_wire_SampleRequest>(*participant_);
  if (!req.ok()) return req.status();
  request_writer_ = std::move(req).value();
  auto rep = dds::Reader::create<poise_wire_SampleReply>(*participant_);
  if (!rep.ok()) return rep.status();
  reply_reader_ = std::move(rep).value();
  auto w = dds::Writer::create<poise_wire_PolicyWeights>(*participant_);
  if (!w.ok()) return w.status();
  weights_writer_ = std::move(w).value();
  auto hb = dds::Writer::create<poise_wire_Heartbeat>(*participant_);
  if (!hb.ok()) return hb.status();
  heartbeat_writer_ = std::move(hb).value();
  if (train_.replay.sampler == "prioritized") {
    auto pw = dds::Writer::create<poise_wire_PriorityUpdate>(*participant_);
    if (!pw.ok()) return pw.status();
    priority_writer_ = std::move(pw).value();
  }
  auto hr = dds::Reader::create<poise_wire_Heartbeat>(*participant_);
  if (!hr.ok()) return hr.status();
  heartbeat_reader_ = std::move(hr).value();
  const std::string evals = (std::filesystem::path(config_.out_dir) / "evals.csv").string();
  if (config_.resume.empty() || !std::filesystem::exists(evals)) {
    std::ofstream csv(evals, std::ios::trunc);
    csv << "env_steps,episodes,updates,success_0.01,success_0.02,success_0.05,mean_final_error,stable_fraction,"
           "successful_stable_fraction,minutes,"
        << CriticSummary::csvHeader() << '\n';
    if (!csv) return invalidArgument("--out: cannot write " + evals);
  }
  auto best = BestPolicyRecord::open(config_.out_dir, train_.best_tolerance, !config_.resume.empty());
  if (!best.ok()) return best.status();
  best_ = std::move(best).value();
  // An untrained residual actor is its base controller, better than the actors' uniform warm-up
  // actions: publish it now (the weights topic is transient-local, so late actors get it too).
  if (agent_->residual()) POISE_RETURN_IF_ERROR(publishWeights());
  learn_thread_ = std::thread([this] { learnLoop(); });
  stats_thread_ = std::thread([this] { statsLoop(); });
  return Status::Ok();
}

void LearnerProcess::stop() {
  if (!started_.load() || stopped_.exchange(true)) return;
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (reply_reader_) reply_reader_->cancel();
  if (heartbeat_reader_) heartbeat_reader_->cancel();
  for (std::thread* t : {&learn_thread_, &stats_thread_})
    if (t->joinable()) t->join();
  if (weights_writer_) (void)weights_writer_->waitForAcks(std::chrono::milliseconds(1000));
  writeStats();
  heartbeat_writer_.reset();
  weights_writer_.reset();
  reply_reader_.reset();
  heartbeat_reader_.reset();
  priority_writer_.reset();
  request_writer_.reset();
  participant_.reset();
}

bool LearnerProcess::done() const {
  if (config_.max_minutes <= 0 || !started_.load()) return false;
  return std::chrono::duration<double>(Clock::now() - started_at_).count() >= config_.max_minutes * 60.0;
}

void LearnerProcess::fail(const Status& s) {
  std::fprintf(stderr, "[poise-learner] error: %s\n", s.message().c_str());
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    error_ = s.message();
  }
  failed_ = true;
}

Status LearnerProcess::publishWeights() {
  const uint64_t version = agent_->updates();
  meta_.version = version;
  meta_.notes = "robot " + model_->name + "; distributed learner " + std::to_string(config_.id) + " updates=" + std::to_string(version);
  const Policy policy = agent_->exportPolicy(meta_);
  const std::vector<uint8_t> bytes = encodePolicy(policy);
  poise_wire_PolicyWeights msg;
  wire::weightsToWire(bytes, policy.meta(), version, &msg);
  POISE_RETURN_IF_ERROR(weights_writer_->write(&msg));
  std::lock_guard<std::mutex> lock(stats_mutex_);
  weights_version_ = version;
  ++weights_published_;
  return Status::Ok();
}

void LearnerProcess::recordWrite(const Status& st, const char* what) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  if (st.ok()) {
    if (std::string(what) == "checkpoint") write_error_.clear();  // the run is durable again
    return;
  }
  std::fprintf(stderr, "[poise-learner] %s: %s\n", what, st.message().c_str());
  ++write_failures_;
  write_error_ = std::string(what) + ": " + st.message();
}

std::string LearnerProcess::writeError() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  return write_error_;
}

Status LearnerProcess::checkpoint() {
  std::string extra;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    extra = std::to_string(agent_->updates()) + " " + std::to_string(weights_version_);
  }
  POISE_RETURN_IF_ERROR(agent_->saveCheckpoint(checkpoint_file_, extra));
  std::lock_guard<std::mutex> lock(stats_mutex_);
  checkpoint_path_ = checkpoint_file_;
  ++checkpoints_written_;
  return Status::Ok();
}

Status LearnerProcess::evaluate(uint64_t env_steps) {
  meta_.version = agent_->updates();
  meta_.notes = "robot " + model_->name + "; distributed learner " + std::to_string(config_.id) + " env_steps=" + std::to_string(env_steps) +
                " updates=" + std::to_string(agent_->updates());
  const Policy policy = agent_->exportPolicy(meta_);
  EvalOptions eo;
  eo.trials = train_.eval_trials;
  eo.shield = train_.eval_shield;
  eo.seed = train_.eval_seed;
  auto rep = evaluatePolicy(policy, model_, train_.env, eo);
  if (!rep.ok()) return rep.status();
  const double minutes = std::chrono::duration<double>(Clock::now() - started_at_).count() / 60.0;
  CriticSummary critic;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    critic = diagnostics_.summary();
    diagnostics_.reset();
  }
  {
    std::ofstream csv((std::filesystem::path(config_.out_dir) / "evals.csv").string(), std::ios::app);
    csv << env_steps << ",-1," << agent_->updates() << ',' << rep->success_rate[0] << ',' << rep->success_rate[1] << ','
        << rep->success_rate[2] << ',' << rep->mean_final_error << ',' << rep->stable_fraction << ','
        << rep->successful_stable_fraction << ',' << minutes << ',' << critic.csvRow() << std::endl;
    if (!csv) return Status(StatusCode::kInternal, "evals.csv: write failed");
  }
  std::fprintf(stderr, "[poise-learner] eval at %llu env steps, %llu updates: success 1cm %.2f 2cm %.2f 5cm %.2f, mean error %.4f m\n",
               static_cast<unsigned long long>(env_steps), static_cast<unsigned long long>(agent_->updates()), rep->success_rate[0],
               rep->success_rate[1], rep->success_rate[2], rep->mean_final_error);
  nlohmann::json e = {{"env_steps", env_steps},
                      {"updates", agent_->updates()},
                      {"success_0.01", rep->success_rate[0]},
                      {"success_0.02", rep->success_rate[1]},
                      {"success_0.05", rep->success_rate[2]},
                      {"mean_final_error", rep->mean_final_error},
                      {"stable_fraction", rep->stable_fraction}};
  auto kept = best_->offer(policy, *rep, static_cast<int64_t>(env_steps), agent_->updates());
  if (!kept.ok()) return kept.status();
  e["best_env_steps"] = best_->envSteps();
  e["best_success"] = best_->success();
  e["best_tolerance"] = best_->tolerance();
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    eval_json_ = e.dump();
  }
  return savePolicy(policy, (std::filesystem::path(config_.out_dir) / ("policy_" + std::to_string(env_steps) + ".bin")).string());
}

void LearnerProcess::followReplay() {
  const std::function<void(const poise_wire_Heartbeat&)> on_heartbeat = [this](const poise_wire_Heartbeat& m) {
    if (m.role == nullptr || std::string(m.role) != "replay" || m.fingerprint != fingerprint_ || m.stats_json == nullptr) return;
    const nlohmann::json j = nlohmann::json::parse(m.stats_json, nullptr, /*allow_exceptions=*/false);
    if (j.is_object() && j.contains("inserted") && j["inserted"].is_number_unsigned())
      env_steps_.store(j["inserted"].get<uint64_t>());
  };
  auto n = heartbeat_reader_->takeEach<poise_wire_Heartbeat>(std::chrono::milliseconds(0), 16, on_heartbeat);
  if (!n.ok()) std::fprintf(stderr, "[poise-learner] heartbeats: %s\n", n.status().message().c_str());
}

void LearnerProcess::learnLoop() {
  const uint32_t batch_size = static_cast<uint32_t>(train_.learner.batch_size);
  const uint32_t min_size = static_cast<uint32_t>(std::max(train_.warmup_steps, train_.learner.batch_size));
  // The replay answers a request within its timeout_ms; one more second covers the transport.
  const auto request_timeout = std::chrono::milliseconds(config_.request_timeout_ms) + std::chrono::seconds(1);
  std::map<uint64_t, Clock::time_point> in_flight;  // request_id -> sent at
  uint64_t next_request = 1;
  Clock::time_point backoff_until = Clock::now();
  std::deque<SampleBatch> ready;

  auto send = [&]() -> Status {
    wire::SampleRequestInfo info;
    info.learner_id = config_.id;
    info.request_id = next_request;
    info.batch_size = batch_size;
    info.min_size = min_size;
    info.timeout_ms = static_cast<uint32_t>(config_.request_timeout_ms);
    poise_wire_SampleRequest msg;
    wire::sampleRequestToWire(info, fingerprint_, &msg);
    POISE_RETURN_IF_ERROR(request_writer_->write(&msg));
    in_flight[next_request++] = Clock::now();
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++requests_sent_;
    return Status::Ok();
  };

  const std::function<void(const poise_wire_SampleReply&)> on_reply = [&](const poise_wire_SampleReply& m) {
    if (m.learner_id != config_.id) return;
    auto it = in_flight.find(m.request_id);
    if (it == in_flight.end()) return;  // late answer to a request we re-sent
    in_flight.erase(it);
    auto r = wire::sampleReplyFromWire(m, fingerprint_, dims_);
    std::lock_guard<std::mutex> lock(stats_mutex_);
    if (!r.ok()) {
      const std::string reason = wire::rejectionReason(r.status());
      const uint64_t n = ++rejected_[reason];
      if (n <= 5 || n % 1000 == 0) std::fprintf(stderr, "[poise-learner] rejected reply: %s\n", r.status().message().c_str());
      return;
    }
    if (!r->served.ok()) {
      ++replies_empty_;
      backoff_until = Clock::now() + std::chrono::milliseconds(200);
      return;
    }
    ++replies_ok_;
    ready.push_back(std::move(r->batch));
  };

  uint64_t since_publish = 0, since_checkpoint = 0;
  auto last_checkpoint_at = Clock::now();
  const auto checkpoint_period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
      config_.checkpoint_every_s > 0 ? config_.checkpoint_every_s : 1e9));
  const uint64_t eval_every = static_cast<uint64_t>(train_.eval_every);
  uint64_t next_eval = (env_steps_.load() / eval_every + 1) * eval_every, last_eval_steps = 0;
  while (!stopping_.load()) {
    const uint64_t env_steps = env_steps_.load();
    if (env_steps >= next_eval) {
      const Status st = evaluate(env_steps);
      recordWrite(st, "eval");
      last_eval_steps = env_steps;
      next_eval = (env_steps / eval_every + 1) * eval_every;
    }
    // Expire unanswered requests, then top up to the prefetch depth.
    const auto now = Clock::now();
    for (auto it = in_flight.begin(); it != in_flight.end();) {
      if (now - it->second > request_timeout) {
        it = in_flight.erase(it);
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++request_timeouts_;
      } else {
        ++it;
      }
    }
    if (now >= backoff_until && request_writer_->matchedReaders() > 0) {
      while (static_cast<int>(in_flight.size()) < config_.prefetch) {
        const Status st = send();
        if (st.code() == StatusCode::kDeadlineExceeded) break;  // replay is slow: retry next round
        if (!st.ok()) return fail(st);
      }
    }
    if (ready.empty()) {
      auto n = reply_reader_->takeEach<poise_wire_SampleReply>(std::chrono::milliseconds(100), 16, on_reply);
      if (!n.ok()) return fail(n.status());
      continue;
    }
    SampleBatch batch = std::move(ready.front());
    ready.pop_front();
    const UpdateMetrics metrics = agent_->update(batch);
    if (priority_writer_ && metrics.td_errors.size() == batch.key.size()) {
      poise_wire_PriorityUpdate msg;
      wire::prioritiesToWire(batch.key, metrics.td_errors, config_.id, fingerprint_, &msg);
      const Status st = priority_writer_->write(&msg);
      if (st.ok()) {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++priority_updates_sent_;
      } else if (st.code() != StatusCode::kDeadlineExceeded) {
        return fail(st);
      }
    }
    double mean_version = 0;
    for (uint64_t v : batch.policy_version) mean_version += static_cast<double>(v);
    if (!batch.policy_version.empty()) mean_version /= static_cast<double>(batch.policy_version.size());
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      updates_ = agent_->updates();
      policy_lag_ = static_cast<double>(weights_version_) - mean_version;
      if (lags_.size() < kLagWindow) lags_.push_back(policy_lag_);
      else lags_[lag_next_] = policy_lag_;
      lag_next_ = (lag_next_ + 1) % kLagWindow;
      critic_loss_ = metrics.critic_loss;
      if (metrics.actor_updated) actor_loss_ = metrics.actor_loss;
      mean_q_ = metrics.mean_q;
      diagnostics_.add(metrics.critic_loss, metrics.q_values, metrics.targets_out_of_range, metrics.actions_near_bound,
                       metrics.actions_counted);
    }
    if (++since_publish >= static_cast<uint64_t>(config_.publish_every)) {
      since_publish = 0;
      const Status st = publishWeights();
      if (st.code() != StatusCode::kOk) std::fprintf(stderr, "[poise-learner] publish: %s\n", st.message().c_str());
    }
    if (++since_checkpoint >= static_cast<uint64_t>(config_.checkpoint_every) || Clock::now() - last_checkpoint_at >= checkpoint_period) {
      since_checkpoint = 0;
      last_checkpoint_at = Clock::now();
      const Status st = checkpoint();
      recordWrite(st, "checkpoint");
    }
  }
  // Drop what the replay still holds for us, then final weights, evaluation and checkpoint (the
  // learn thread owns the Agent).
  if (!in_flight.empty()) {
    wire::SampleRequestInfo cancel;
    cancel.learner_id = config_.id;
    cancel.request_id = next_request - 1;
    cancel.cancel = true;
    poise_wire_SampleRequest msg;
    wire::sampleRequestToWire(cancel, fingerprint_, &msg);
    (void)request_writer_->write(&msg);
  }
  const uint64_t final_steps = env_steps_.load();
  if (agent_->updates() > 0 && final_steps > last_eval_steps) {
    const Status ev = evaluate(final_steps);
    recordWrite(ev, "final eval");
  }
  if (!best_->empty()) {
    // The run's best against the classical base it started from, on the same trials.
    EvalOptions eo;
    eo.trials = train_.eval_trials;
    eo.shield = train_.eval_shield;
    eo.seed = train_.eval_seed;
    auto best = loadPolicy(best_->policyPath(), model_->fingerprint);
    auto cmp = best.ok() ? compareWithBase(model_, train_.env, eo, train_.learner, best_->tolerance(), *best)
                         : Result<BaseComparison>(best.status());
    if (!cmp.ok()) {
      std::fprintf(stderr, "[poise-learner] base comparison: %s\n", cmp.status().message().c_str());
    } else {
      std::fprintf(stderr, "[poise-learner] %s\n", cmp->verdict().c_str());
      const nlohmann::json r = {{"policy_path", best_->policyPath()}, {"env_steps", best_->envSteps()}, {"tolerance", cmp->tolerance},
                                {"success", cmp->best_success},    {"base", cmp->base},               {"base_success", cmp->base_success},
                                {"beats_base", cmp->beats_base()}, {"worse_than_base", cmp->worse_than_base()},
                                {"paired", {{"trials", cmp->paired.trials}, {"diff", cmp->paired.diff},
                                            {"ci95", {cmp->paired.ci_low, cmp->paired.ci_high}}, {"only_policy", cmp->paired.only_a},
                                            {"only_base", cmp->paired.only_b}, {"mcnemar_p", cmp->paired.p_value}}},
                                {"verdict", cmp->verdict()}};
      std::lock_guard<std::mutex> lock(stats_mutex_);
      result_json_ = r.dump();
    }
  }
  if (agent_->updates() > 0) {
    meta_.version = agent_->updates();
    const Status sp = savePolicy(agent_->exportPolicy(meta_), (std::filesystem::path(config_.out_dir) / "policy.bin").string());
    recordWrite(sp, "final policy");
    const Status pub = publishWeights();
    if (!pub.ok()) std::fprintf(stderr, "[poise-learner] final publish: %s\n", pub.message().c_str());
  }
  const Status st = checkpoint();
  if (!st.ok()) recordWrite(st, "final checkpoint");
}

void LearnerProcess::statsLoop() {
  runEvery(wake_mutex_, wake_, stopping_, config_.stats_every_s, [this] {
    followReplay();
    writeStats();
  });
}

std::string LearnerProcess::statsJson() const {
  nlohmann::json j;
  j["id"] = config_.id;
  char fp[24];
  std::snprintf(fp, sizeof fp, "0x%016llx", static_cast<unsigned long long>(fingerprint_));
  j["fingerprint"] = fp;
  std::lock_guard<std::mutex> lock(stats_mutex_);
  j["updates"] = updates_;
  j["updates_per_s"] = updates_per_s_;
  j["weights_version"] = weights_version_;
  j["weights_published"] = weights_published_;
  j["policy_lag"] = policy_lag_;
  j["requests_sent"] = requests_sent_;
  j["replies_ok"] = replies_ok_;
  j["replies_empty"] = replies_empty_;
  j["request_timeouts"] = request_timeouts_;
  j["rejected"] = nlohmann::json::object();
  for (const auto& [reason, n] : rejected_) j["rejected"][reason] = n;
  j["checkpoint_path"] = checkpoint_path_;
  j["checkpoints_written"] = checkpoints_written_;
  j["critic_loss"] = critic_loss_;
  j["actor_loss"] = actor_loss_;
  j["mean_q"] = mean_q_;
  {
    const CriticSummary c = diagnostics_.summary();
    // NaN (nothing counted yet) is not JSON: null.
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    j["critic"] = {{"updates", c.updates},
                   {"q_mean", num(c.q_mean)},
                   {"q_p01", num(c.q_p01)},
                   {"q_p99", num(c.q_p99)},
                   {"critic_loss_median", num(c.critic_loss_median)},
                   {"targets_out_of_range", num(c.targets_out_of_range)},
                   {"actions_near_bound", num(c.actions_near_bound)}};
  }
  j["error"] = error_;
  j["write_error"] = write_error_;
  j["write_failures"] = write_failures_;
  j["uptime_s"] = std::chrono::duration<double>(Clock::now() - started_at_).count();
  j["env_steps"] = env_steps_.load();
  j["priority_updates_sent"] = priority_updates_sent_;
  j["resumed_from"] = resumed_from_;
  j["resumed_updates"] = resumed_updates_;
  if (!lags_.empty()) {
    std::vector<double> sorted = lags_;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    j["policy_lag_median"] = sorted[sorted.size() / 2];
  } else {
    j["policy_lag_median"] = 0.0;
  }
  if (!eval_json_.empty()) j["eval"] = nlohmann::json::parse(eval_json_);
  if (!result_json_.empty()) j["result"] = nlohmann::json::parse(result_json_);
  return j.dump();
}

void LearnerProcess::writeStats() {
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    const auto now = Clock::now();
    const double dt = std::chrono::duration<double>(now - rate_at_).count();
    if (dt > 0.5) {
      updates_per_s_ = static_cast<double>(updates_ - rate_updates_) / dt;
      rate_updates_ = updates_;
      rate_at_ = now;
    }
  }
  const std::string json = statsJson();
  if (!config_.stats_path.empty()) {
    const Status st = writeFileAtomically(config_.stats_path, json + "\n");
    if (!st.ok()) std::fprintf(stderr, "[poise-learner] stats: %s\n", st.message().c_str());
  }
  if (heartbeat_writer_) {
    uint64_t sequence_number;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      sequence_number = heartbeat_seq_++;
    }
    const Status st = publishHeartbeat(*heartbeat_writer_, "learner", config_.id, fingerprint_, sequence_number, json);
    if (!st.ok()) std::fprintf(stderr, "[poise-learner] heartbeat: %s\n", st.message().c_str());
  }
}

}  // namespace poise
