#include "learner/trainer.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "actor/best_policy.h"
#include "learner/run_base.h"
#include "actor/dls_baseline.h"
#include "common/atomic_file.h"
#include "learner/agent.h"
#include "learner/critic_diagnostics.h"

namespace poise {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double minutesSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count() / 60.0; }

// The files a run writes into out_dir (trainer.h), the ones that mark an earlier run.
bool isRunFile(const std::string& name) {
  for (const char* n : {"config.txt", "episodes.csv", "evals.csv", "policy.bin", "policy_best.bin", "best.json", "checkpoint.bin",
                        "replay.bin", "summary.json"})
    if (name == n) return true;
  return name.rfind("policy_", 0) == 0 && name.size() > 4 && name.compare(name.size() - 4, 4, ".bin") == 0;
}

// A new run into a folder holding an earlier one would mix them (appended CSVs, old policies
// beside new): refused unless told to start over, which deletes the earlier run's files.
Status prepareOutDir(const TrainConfig& cfg) {
  std::error_code ec;
  fs::create_directories(cfg.out_dir, ec);
  if (ec) return invalidArgument("train.out_dir: cannot create '" + cfg.out_dir + "': " + ec.message());
  if (Status st = checkWritableFolder(cfg.out_dir); !st.ok()) return invalidArgument("train.out_dir: '" + cfg.out_dir + "' is not writable: " + st.message());
  if (!cfg.resume.empty()) return Status::Ok();
  std::vector<fs::path> earlier;
  for (const auto& e : fs::directory_iterator(cfg.out_dir, ec))
    if (isRunFile(e.path().filename().string())) earlier.push_back(e.path());
  if (earlier.empty()) return Status::Ok();
  std::sort(earlier.begin(), earlier.end());
  if (!cfg.overwrite)
    return invalidArgument("train.out_dir: '" + cfg.out_dir + "' holds an earlier run (" + earlier.front().filename().string() +
                           "); continue it with --resume " + cfg.out_dir + "/checkpoint.bin, or start over with --overwrite");
  for (const fs::path& p : earlier) fs::remove(p, ec);
  if (ec) return invalidArgument("train.overwrite: cannot delete the earlier run in '" + cfg.out_dir + "': " + ec.message());
  std::fprintf(stderr, "--overwrite: deleted the earlier run's %zu files in %s\n", earlier.size(), cfg.out_dir.c_str());
  return Status::Ok();
}


}  // namespace

void TrainConfig::bind(ConfigBinder& b) {
  b.bind("robot", &robot);
  b.bind("preset", &preset);
  env.bind(b);
  learner.bind(b);
  replay.bind(b);
  noise.bind(b);
  b.bind("train.total_steps", &total_steps);
  b.bind("train.warmup_steps", &warmup_steps);
  b.bind("train.updates_per_step", &updates_per_step);
  b.bind("train.weights_every", &weights_every);
  b.bind("train.eval_every", &eval_every);
  b.bind("train.eval_trials", &eval_trials);
  b.bind("train.eval_shield", &eval_shield);
  b.bind("train.eval_seed", &eval_seed);
  b.bind("train.best_tolerance", &best_tolerance);
  b.bind("train.checkpoint_every", &checkpoint_every);
  b.bind("train.max_minutes", &max_minutes);
  b.bind("train.threads", &threads);
  b.bind("train.out_dir", &out_dir);
  b.bind("train.resume", &resume);
  b.bind("train.overwrite", &overwrite);
}

Status TrainConfig::validate() const {
  POISE_RETURN_IF_ERROR(env.validate());
  POISE_RETURN_IF_ERROR(learner.validate());
  POISE_RETURN_IF_ERROR(replay.validate());
  POISE_RETURN_IF_ERROR(noise.validate());
  if (total_steps <= 0) return invalidArgument("train.total_steps: must be > 0");
  if (warmup_steps < learner.batch_size) return invalidArgument("train.warmup_steps: must be >= learner.batch_size");
  if (overwrite && !resume.empty()) return invalidArgument("train.overwrite: starts the run over; it cannot be given with train.resume");
  if (updates_per_step < 0 || weights_every < 1 || eval_every < 1 || eval_trials < 1 || checkpoint_every < 1 || threads < 1)
    return invalidArgument("train: updates_per_step >= 0, weights_every, eval_every, eval_trials, checkpoint_every, threads >= 1");
  const std::vector<double> tolerances = EvalOptions{}.tolerances;  // what every evaluation reports
  if (std::find(tolerances.begin(), tolerances.end(), best_tolerance) == tolerances.end())
    return invalidArgument("train.best_tolerance: must be one of the evaluation's tolerances 0.01, 0.02, 0.05 (got " +
                           std::to_string(best_tolerance) + ")");
  if (replay.her_fraction > 0) POISE_RETURN_IF_ERROR(ReachEnv::checkRelabeling(env));
  if (learner.residual != "none" && !dlsBaseReadsLayout(env.state))
    return invalidArgument("learner.residual: the " + learner.residual + " base reads the guarded state; set env.state: guarded (got '" + env.state + "')");
  return Status::Ok();
}

Status loadTrainConfig(const std::string& preset_path, const std::vector<std::string>& overrides, TrainConfig* config) {
  ConfigBinder b;
  config->bind(b);
  if (!preset_path.empty()) POISE_RETURN_IF_ERROR(b.loadYamlFile(preset_path));
  for (const std::string& o : overrides) POISE_RETURN_IF_ERROR(b.setAssignment(o).withContext("--set"));
  return config->validate();
}

Result<TrainSummary> runTraining(const TrainConfig& cfg, const std::function<bool()>& stop_requested) {
  POISE_RETURN_IF_ERROR(cfg.validate());
  tuneMallocForTraining();
  torch::set_num_threads(cfg.threads);
  const std::string blas = loadedBlas();
  if (blas == "reference")
    std::fprintf(stderr, "warning: LibTorch runs on the reference BLAS (13-19x slower); install libopenblas0-openmp\n");
  auto model = loadRobotModel(cfg.robot.empty() ? defaultRobotConfigPath() : cfg.robot);
  if (!model.ok()) return model.status();
  auto env_r = ReachEnv::create(*model, cfg.env);
  if (!env_r.ok()) return env_r.status();
  ReachEnv env = std::move(env_r).value();
  const int S = env.stateSize(), A = env.actionSize();

  POISE_RETURN_IF_ERROR(prepareOutDir(cfg));
  {
    ConfigBinder b;
    TrainConfig copy = cfg;
    copy.bind(b);
    POISE_RETURN_IF_ERROR(writeFileAtomically(cfg.out_dir + "/config.txt", b.dump() + "blas: " + blas + "\n"));
  }

  const EnvConfig env_cfg = cfg.env;
  GoalRelabeler relabel = nullptr;
  if (cfg.replay.her_fraction > 0)
    relabel = [env_cfg, A](float* s, float* s2, float* r, float* term, const float* goal, bool safe) {
      ReachEnv::relabelGoal(env_cfg, A, s, s2, r, term, goal, safe);
    };
  ReplayBuffer replay({S, A, 3}, cfg.replay, relabel);
  Agent agent(S, A, env.actionBound(), cfg.learner);
  const ReachEnv::ValueRange range = ReachEnv::valueRange(**model, cfg.env, env.hand(), cfg.learner.gamma);
  agent.setValueRange(range.q_min, range.q_max);
  CriticDiagnostics diagnostics(cfg.learner.seed);
  GaussianExploration noise(cfg.noise, cfg.env.seed * 7919 + 1);

  int64_t env_steps = 0, episodes = 0;
  const bool resuming = !cfg.resume.empty();
  if (resuming) {
    auto extra = agent.loadCheckpoint(cfg.resume);
    if (!extra.ok()) return extra.status();
    std::istringstream ss(*extra);
    ss >> env_steps >> episodes >> env.rng().engine() >> noise.rng().engine();
    if (!ss) return dataLoss(cfg.resume + ": extra state unreadable");
    POISE_RETURN_IF_ERROR(replay.load(fs::path(cfg.resume).parent_path().string() + "/replay.bin"));
  }
  char limit[48] = "";
  if (cfg.max_minutes > 0) std::snprintf(limit, sizeof limit, " or %g minutes", cfg.max_minutes);
  std::fprintf(stderr, "training preset %s (seed %llu) into %s: up to %lld env steps%s, from %lld; BLAS %s; returns in [%.1f, %.1f]\n",
               cfg.preset.c_str(), static_cast<unsigned long long>(cfg.env.seed), cfg.out_dir.c_str(), static_cast<long long>(cfg.total_steps),
               limit, static_cast<long long>(env_steps), blas.c_str(), range.q_min, range.q_max);

  std::ofstream episodes_csv(cfg.out_dir + "/episodes.csv", resuming ? std::ios::app : std::ios::trunc);
  std::ofstream evals_csv(cfg.out_dir + "/evals.csv", resuming ? std::ios::app : std::ios::trunc);
  if (!resuming) {
    episodes_csv << "episode,env_steps,updates,return,mean_q,final_error,reached,unsafe_steps,sigma,policy_lag,minutes\n";
    evals_csv << "env_steps,episodes,updates,success_0.01,success_0.02,success_0.05,mean_final_error,stable_fraction,successful_stable_fraction,minutes,"
              << CriticSummary::csvHeader() << '\n';
  }

  PolicyMeta meta;
  meta.robot_fingerprint = (*model)->fingerprint;
  meta.state_layout = cfg.env.state;
  meta.hand = cfg.env.hand;
  meta.preset = cfg.preset;
  auto exportNow = [&]() {
    meta.version = agent.updates();
    meta.notes = "robot " + (*model)->name + "; env_steps=" + std::to_string(env_steps) + " updates=" + std::to_string(agent.updates());
    return agent.exportPolicy(meta);
  };
  Policy acting = exportNow();
  uint64_t acting_version = agent.updates();
  Policy::Workspace ws;

  auto best = BestPolicyRecord::open(cfg.out_dir, cfg.best_tolerance, resuming);
  if (!best.ok()) return best.status();

  const auto t0 = Clock::now();
  TrainSummary summary;
  Eigen::VectorXd action(A);
  std::vector<float> s(S), s2(S), act(A), achieved(3);
  SampleBatch batch;
  EvalReport last_eval;
  auto evaluate = [&]() -> Status {
    const Policy p = exportNow();
    EvalOptions eo;
    eo.trials = cfg.eval_trials;
    eo.shield = cfg.eval_shield;
    eo.seed = cfg.eval_seed;
    auto rep = evaluatePolicy(p, *model, cfg.env, eo);
    if (!rep.ok()) return rep.status();
    last_eval = *rep;
    const CriticSummary critic = diagnostics.summary();
    diagnostics.reset();
    evals_csv << env_steps << ',' << episodes << ',' << agent.updates() << ',' << rep->success_rate[0] << ',' << rep->success_rate[1] << ','
              << rep->success_rate[2] << ',' << rep->mean_final_error << ',' << rep->stable_fraction << ',' << rep->successful_stable_fraction << ','
              << minutesSince(t0) << ',' << critic.csvRow() << std::endl;
    if (!evals_csv) return Status(StatusCode::kInternal, cfg.out_dir + "/evals.csv: write failed");
    std::fprintf(stderr, "[eval] steps %lld  success 1cm %.2f  2cm %.2f  5cm %.2f  mean err %.4f m  stable %.4f  Q %.1f [%.1f, %.1f]  loss %.3g  "
                 "targets out %.4f  actions at bound %.3f  (%.1f min)\n",
                 static_cast<long long>(env_steps), rep->success_rate[0], rep->success_rate[1], rep->success_rate[2], rep->mean_final_error,
                 rep->stable_fraction, critic.q_mean, critic.q_p01, critic.q_p99, critic.critic_loss_median, critic.targets_out_of_range,
                 critic.actions_near_bound, minutesSince(t0));
    auto kept = best->offer(p, *rep, env_steps, agent.updates());
    if (!kept.ok()) return kept.status();
    return savePolicy(p, cfg.out_dir + "/policy_" + std::to_string(env_steps) + ".bin");
  };
  auto checkpoint = [&]() -> Status {
    POISE_RETURN_IF_ERROR(replay.save(cfg.out_dir + "/replay.bin"));
    std::ostringstream extra;
    extra << env_steps << ' ' << episodes << ' ' << env.rng().engine() << ' ' << noise.rng().engine();
    summary.checkpoint_path = cfg.out_dir + "/checkpoint.bin";
    return agent.saveCheckpoint(summary.checkpoint_path, extra.str());
  };

  for (;;) {
    if (env_steps >= cfg.total_steps) {
      summary.stop_reason = "steps";
      break;
    }
    if (cfg.max_minutes > 0 && minutesSince(t0) >= cfg.max_minutes) {
      summary.stop_reason = "minutes";
      break;
    }
    if (stop_requested && stop_requested()) {
      summary.stop_reason = "requested";
      std::fprintf(stderr, "stop requested at %lld env steps: final evaluation and checkpoint\n", static_cast<long long>(env_steps));
      break;
    }
    POISE_RETURN_IF_ERROR(env.reset());
    double ret = 0.0, q_sum = 0.0;
    int q_count = 0, unsafe = 0;
    StepResult r;
    do {
      const Eigen::VectorXd state = env.state();
      // A residual actor warms up on its base controller plus noise instead of uniform actions.
      if (env_steps < cfg.warmup_steps && !agent.residual()) {
        for (int a = 0; a < A; ++a) action[a] = noise.rng().uniform(-env.actionBound(), env.actionBound());
      } else {
        acting.act(state, action, ws);
        noise.perturb(action, env.actionBound(), static_cast<double>(env_steps));
      }
      r = env.step(action);
      ++env_steps;
      ret += r.reward;
      unsafe += !(r.stable && r.collision_free);
      for (int i = 0; i < S; ++i) {
        s[i] = static_cast<float>(state[i]);
        s2[i] = static_cast<float>(env.state()[i]);
      }
      for (int a = 0; a < A; ++a) act[a] = static_cast<float>(std::clamp(action[a], -env.actionBound(), env.actionBound()));
      const Eigen::Vector3d hand = env.handPosition();
      for (int k = 0; k < 3; ++k) achieved[k] = static_cast<float>(hand[k]);
      TransitionView tv{s.data(), act.data(), static_cast<float>(r.reward), s2.data(), r.done, achieved.data(), r.stable && r.collision_free,
                        0, static_cast<uint64_t>(episodes), static_cast<uint32_t>(env.steps()), acting_version};
      replay.insert(tv);
      if (env_steps >= cfg.warmup_steps) {
        for (int u = 0; u < cfg.updates_per_step; ++u) {
          if (!replay.sample(cfg.learner.batch_size, &batch, cfg.learner.batch_size)) break;
          const UpdateMetrics m = agent.update(batch);
          diagnostics.add(m.critic_loss, m.q_values, m.targets_out_of_range, m.actions_near_bound, m.actions_counted);
          if (cfg.replay.sampler == "prioritized") replay.updatePriorities(batch.key, m.td_errors);
          q_sum += m.mean_q;
          ++q_count;
          if (agent.updates() - acting_version >= static_cast<uint64_t>(cfg.weights_every)) {
            acting = exportNow();
            acting_version = agent.updates();
          }
        }
      }
      if (env_steps % cfg.eval_every == 0) POISE_RETURN_IF_ERROR(evaluate());
      if (env_steps % cfg.checkpoint_every == 0) POISE_RETURN_IF_ERROR(checkpoint());
    } while (!r.done && !r.truncated);
    ++episodes;
    episodes_csv << episodes << ',' << env_steps << ',' << agent.updates() << ',' << ret << ',' << (q_count ? q_sum / q_count : 0.0) << ','
                 << r.distance << ',' << r.done << ',' << unsafe << ',' << noise.sigma(static_cast<double>(env_steps)) << ','
                 << (agent.updates() - acting_version) << ',' << minutesSince(t0) << '\n';
    episodes_csv.flush();  // one small write per episode, so a killed run keeps every finished episode
    if (episodes % 200 == 0) {
      std::fprintf(stderr, "episode %lld  steps %lld  updates %llu  return %.1f  final err %.3f  %.1f min\n", static_cast<long long>(episodes),
                   static_cast<long long>(env_steps), static_cast<unsigned long long>(agent.updates()), ret, r.distance, minutesSince(t0));
    }
  }
  POISE_RETURN_IF_ERROR(evaluate());
  POISE_RETURN_IF_ERROR(checkpoint());
  summary.policy_path = cfg.out_dir + "/policy.bin";
  POISE_RETURN_IF_ERROR(savePolicy(exportNow(), summary.policy_path));
  summary.env_steps = env_steps;
  summary.episodes = episodes;
  summary.updates = agent.updates();
  summary.minutes = minutesSince(t0);
  summary.final_eval = last_eval;
  if (!best->empty()) {
    summary.best_policy_path = best->policyPath();
    summary.best_env_steps = best->envSteps();
    summary.best_success = best->success();
    EvalOptions eo;
    eo.trials = cfg.eval_trials;
    eo.shield = cfg.eval_shield;
    eo.seed = cfg.eval_seed;
    auto best_policy = loadPolicy(best->policyPath(), (*model)->fingerprint);
    if (!best_policy.ok()) return best_policy.status().withContext("best policy");
    auto cmp = compareWithBase(*model, cfg.env, eo, cfg.learner, cfg.best_tolerance, *best_policy);
    if (!cmp.ok()) return cmp.status();
    summary.base = *cmp;
    std::fprintf(stderr, "%s\n", cmp->verdict().c_str());
  }
  return summary;
}

}  // namespace poise
