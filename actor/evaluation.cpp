#include "actor/evaluation.h"

#include <algorithm>

#include "actor/safety_shield.h"

namespace poise {

namespace {

// The environment the policy was trained for: its layout and hand, checked against the robot.
Result<EnvConfig> policyEnv(const Policy& policy, const RobotModelPtr& model, EnvConfig env) {
  const PolicyMeta& meta = policy.meta();
  if (meta.robot_fingerprint != 0 && meta.robot_fingerprint != model->fingerprint)
    return invalidArgument("policy: robot_fingerprint does not match the robot '" + model->name + "' (trained on another robot or config)");
  env.state = meta.state_layout;
  env.hand = meta.hand;
  if (Status st = env.validate(); !st.ok()) return invalidArgument("policy: " + st.message());
  const int state_size = ReachEnv::stateSizeFor(env.state, model->numActuated());
  if (state_size != meta.state_size || model->numActuated() != meta.action_size)
    return invalidArgument("policy: state_size/action_size " + std::to_string(meta.state_size) + "/" + std::to_string(meta.action_size) +
                           " do not match the environment's " + std::to_string(state_size) + "/" + std::to_string(model->numActuated()));
  return env;
}

}  // namespace

Result<EvalReport> evaluatePolicy(const Policy& policy, RobotModelPtr model, EnvConfig env, const EvalOptions& opt) {
  auto checked = policyEnv(policy, model, std::move(env));
  if (!checked.ok()) return checked.status();
  env = *checked;
  Policy::Workspace ws;
  return evaluateController([&](const ReachEnv& e, Eigen::VectorXd& action) { policy.act(e.state(), action, ws); }, std::move(model), env,
                            opt);
}

Result<EpisodeRecord> rolloutPolicy(const Policy& policy, RobotModelPtr model, EnvConfig env, const Eigen::VectorXd& q_start,
                                    const Eigen::Vector3d& p_W_goal, double tolerance, bool shield) {
  auto checked = policyEnv(policy, model, std::move(env));
  if (!checked.ok()) return checked.status();
  if (!(tolerance > 0.0)) return invalidArgument("tolerance: must be > 0");
  if (!p_W_goal.allFinite()) return invalidArgument("goal: not a finite point");
  checked->reach_threshold = tolerance;
  auto created = ReachEnv::create(model, *checked);
  if (!created.ok()) return created.status();
  ReachEnv& e = *created;
  POISE_RETURN_IF_ERROR(e.resetTo(q_start, p_W_goal));
  EpisodeRecord rec;
  auto record = [&](bool safe) {
    rec.q.push_back(e.q());
    rec.hand_W.push_back(e.handPosition());
    rec.zmp_W.push_back(e.zmp());
    rec.margin.push_back(e.margin());
    rec.safe.push_back(safe);
  };
  record(true);
  Policy::Workspace ws;
  SafetyShield safety;
  Eigen::VectorXd action(e.actionSize());
  StepResult r;
  r.distance = (e.handPosition() - e.goal()).norm();
  bool all_safe = true;
  do {
    policy.act(e.state(), action, ws);
    if (shield) safety.filter(e, action);
    r = e.step(action);
    const bool safe = r.stable && r.collision_free;
    if (!safe && rec.first_unsafe_step < 0) rec.first_unsafe_step = static_cast<int>(rec.q.size());
    all_safe = all_safe && safe;
    record(safe);
  } while (!r.done && !r.truncated);
  rec.final_error = r.distance;
  rec.reached = all_safe && r.distance < tolerance;
  return rec;
}

Result<EvalReport> evaluateBaseline(const DlsBaseline& baseline, RobotModelPtr model, EnvConfig env, const EvalOptions& opt) {
  env.state = DlsBaselineConfig::kLayout;
  return evaluateController([&](const ReachEnv& e, Eigen::VectorXd& action) { baseline.act(e, action); }, std::move(model), env, opt);
}

Result<EvalReport> evaluateController(const Controller& controller, RobotModelPtr model, EnvConfig env, const EvalOptions& opt) {
  env.seed = opt.seed;
  if (!opt.tolerances.empty()) env.reach_threshold = *std::min_element(opt.tolerances.begin(), opt.tolerances.end());
  auto created = ReachEnv::create(model, env);
  if (!created.ok()) return created.status();
  ReachEnv& e = *created;
  if (opt.trials <= 0) return invalidArgument("trials: must be > 0");

  EvalReport rep;
  rep.trials = opt.trials;
  rep.tolerances = opt.tolerances;
  rep.success_rate.assign(opt.tolerances.size(), 0.0);
  const double largest = opt.tolerances.empty() ? 0.0 : *std::max_element(opt.tolerances.begin(), opt.tolerances.end());
  std::vector<double> errors;
  long steps = 0, stable_steps = 0, free_steps = 0, success_steps = 0, success_stable = 0, near_steps = 0, near_stable = 0,
       unsafe_trials = 0;
  SafetyShield shield;
  Eigen::VectorXd action(e.actionSize());
  const Eigen::VectorXd lower = e.model().actuatedLower(), upper = e.model().actuatedUpper();
  for (int t = 0; t < opt.trials; ++t) {
    POISE_RETURN_IF_ERROR(e.reset());
    bool safe = true;
    StepResult r;
    r.distance = (e.handPosition() - e.goal()).norm();
    long trial_stable = 0;
    int n = 0;
    TrialRecord rec;
    rec.start_error = rec.min_error = r.distance;
    do {
      controller(e, action);
      if (opt.shield) shield.filter(e, action);
      r = e.step(action);
      ++n;
      stable_steps += r.stable;
      free_steps += r.collision_free;
      trial_stable += r.stable && r.collision_free;
      rec.unstable_steps += !r.stable;
      rec.colliding_steps += !r.collision_free;
      if (rec.first_unsafe_step < 0 && !(r.stable && r.collision_free)) rec.first_unsafe_step = n;
      rec.min_error = std::min(rec.min_error, r.distance);
      rec.return_sum += r.reward;
      safe = safe && r.stable && r.collision_free;
    } while (!r.done && !r.truncated);
    rec.final_error = r.distance;
    rec.steps = n;
    for (int i = 0; i < e.actionSize(); ++i) rec.joints_at_limit += e.q()[i] < lower[i] + 0.01 || e.q()[i] > upper[i] - 0.01;
    rep.mean_return += rec.return_sum / opt.trials;
    rep.per_trial.push_back(rec);
    steps += n;
    errors.push_back(r.distance);
    unsafe_trials += !safe;
    for (size_t k = 0; k < opt.tolerances.size(); ++k)
      if (safe && r.distance < opt.tolerances[k]) rep.success_rate[k] += 1.0;
    if (r.distance < largest) {
      near_steps += n;
      near_stable += trial_stable;
      if (safe) {
        success_steps += n;
        success_stable += trial_stable;
      }
    }
  }
  for (double& s : rep.success_rate) s /= opt.trials;
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  double sum = 0.0;
  for (double x : errors) sum += x;
  rep.mean_final_error = sum / opt.trials;
  rep.median_final_error = sorted[sorted.size() / 2];
  rep.stable_fraction = static_cast<double>(stable_steps) / steps;
  rep.collision_free_fraction = static_cast<double>(free_steps) / steps;
  rep.successful_stable_fraction = success_steps ? static_cast<double>(success_stable) / success_steps : 1.0;
  rep.near_goal_stable_fraction = near_steps ? static_cast<double>(near_stable) / near_steps : 1.0;
  rep.mean_steps = static_cast<double>(steps) / opt.trials;
  rep.unsafe_trial_fraction = static_cast<double>(unsafe_trials) / opt.trials;
  rep.shield = opt.shield;
  rep.shield_intervention_fraction = static_cast<double>(shield.interventions()) / steps;
  return rep;
}

}  // namespace poise
