#include "deploy/ik_solver.h"

#include <Eigen/Cholesky>
#include <cmath>

#include "common/kinematics.h"
#include "common/self_collision.h"

namespace poise {
namespace {

// Length of the kinematic chain from the root to the end effector's tip (joint offsets + tip).
double chainLength(const RobotModel& m, int ee) {
  double len = m.end_effectors[ee].p_L_tip.norm();
  for (int l = m.end_effectors[ee].link; l >= 0 && m.links[l].parent >= 0; l = m.links[l].parent) len += m.links[l].X_parent_joint.p.norm();
  return len;
}

struct Recorder {
  const RobotModel& model;
  bool keep_path;
  KinematicsData data;
  IkSolution* out;

  void add(const ReachEnv& env, const Eigen::Vector2d& zmp, double margin) {
    forwardKinematics(model, data, model.fullConfiguration(env.q()));
    const double d = minCollisionDistance(model, data, model.collision_pairs).distance;
    out->min_collision_distance = std::min(out->min_collision_distance, d);
    out->min_stability_margin = std::min(out->min_stability_margin, margin);
    if (!keep_path) return;
    out->trajectory.push_back(env.q());
    out->hand_path.push_back(env.handPosition());
    out->zmp_path.push_back(zmp);
  }
};

}  // namespace

IkSolver::IkSolver(RobotModelPtr model, EnvConfig env, std::vector<Policy> policies)
    : model_(std::move(model)), env_(std::move(env)), policies_(std::move(policies)) {
  for (int e = 0; e < static_cast<int>(model_->end_effectors.size()); ++e) reach_radius_ = std::max(reach_radius_, chainLength(*model_, e));
}

Result<std::unique_ptr<IkSolver>> IkSolver::create(RobotModelPtr model, EnvConfig env, std::vector<Policy> policies) {
  POISE_RETURN_IF_ERROR(env.validate());
  for (const Policy& p : policies) {
    if (p.meta().robot_fingerprint != model->fingerprint)
      return invalidArgument("policy for hand '" + p.meta().hand + "': trained on another robot (fingerprint mismatch)");
    if (model->findEndEffector(p.meta().hand) < 0) return invalidArgument("policy: hand '" + p.meta().hand + "' is not an end effector of " + model->name);
    if (p.meta().action_size != model->numActuated()) return invalidArgument("policy: action_size does not match the robot's actuated joints");
    if (p.meta().state_size != ReachEnv::stateSizeFor(p.meta().state_layout, model->numActuated()))
      return invalidArgument("policy: state_size does not match its state_layout '" + p.meta().state_layout + "'");
  }
  return std::unique_ptr<IkSolver>(new IkSolver(std::move(model), std::move(env), std::move(policies)));
}

const Policy* IkSolver::policyFor(const std::string& hand) const {
  for (const Policy& p : policies_)
    if (p.meta().hand == hand) return &p;
  return nullptr;
}

Status IkSolver::validate(const std::string& hand, const Eigen::VectorXd& q, const Eigen::Vector3d& goal, const IkOptions& o) const {
  const RobotModel& m = *model_;
  const int ee = m.findEndEffector(hand);
  if (ee < 0) return invalidArgument("hand: unknown end effector '" + hand + "'");
  if (q.size() != m.numActuated())
    return invalidArgument("start: expected " + std::to_string(m.numActuated()) + " joint values, got " + std::to_string(q.size()));
  for (int a = 0; a < q.size(); ++a) {
    const JointInfo& j = m.joints[m.actuated[a]];
    if (!std::isfinite(q[a])) return invalidArgument("start." + j.name + ": not a finite number");
    if (q[a] < j.lower - 1e-9 || q[a] > j.upper + 1e-9)
      return invalidArgument("start." + j.name + ": " + std::to_string(q[a]) + " outside the joint limits [" + std::to_string(j.lower) + ", " +
                             std::to_string(j.upper) + "]");
  }
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(goal[k])) return invalidArgument(std::string("goal.") + "xyz"[k] + ": not a finite number");
  KinematicsData data(m);
  forwardKinematics(m, data, m.q_nominal);
  const Eigen::Vector3d p_W_root = data.X_W_link[0].p;
  const double reach = chainLength(m, ee);
  if ((goal - p_W_root).norm() > reach)
    return invalidArgument("goal: " + std::to_string((goal - p_W_root).norm()) + " m from the robot's root, beyond the " + hand +
                           " hand's reach of " + std::to_string(reach) + " m");
  if (!(o.tolerance >= 1e-5 && o.tolerance <= 0.1)) return invalidArgument("tolerance: must be in [1e-5, 0.1] m, got " + std::to_string(o.tolerance));
  if (o.max_policy_steps < 0 || o.max_policy_steps > 10000) return invalidArgument("max_policy_steps: must be in [0, 10000]");
  if (o.max_refine_steps < 0 || o.max_refine_steps > 10000) return invalidArgument("max_refine_steps: must be in [0, 10000]");
  if (!(o.stability_margin >= 0.0 && o.stability_margin < 0.1)) return invalidArgument("stability_margin: must be in [0, 0.1) m");
  return Status::Ok();
}

Result<IkSolution> IkSolver::solve(const std::string& hand, const Eigen::VectorXd& q_start, const Eigen::Vector3d& goal,
                                   const IkOptions& o) const {
  POISE_RETURN_IF_ERROR(validate(hand, q_start, goal, o));
  const RobotModel& m = *model_;
  const int n = m.numActuated();
  const Policy* policy = o.use_policy ? policyFor(hand) : nullptr;
  EnvConfig cfg = env_;
  cfg.hand = hand;
  cfg.max_steps = o.max_policy_steps + o.max_refine_steps + 2;
  cfg.reach_threshold = o.tolerance;
  cfg.stability_margin = 0.0;
  if (policy) cfg.state = policy->meta().state_layout;
  ReachEnv env(model_, cfg), trial(model_, cfg);
  if (!env.isRestingStable(q_start)) return invalidArgument("start: the start configuration is not statically stable and collision-free");
  POISE_RETURN_IF_ERROR(env.resetTo(q_start, goal));

  IkSolution sol;
  sol.policy_version = policy ? policy->meta().version : 0;
  sol.min_collision_distance = 1e9;
  sol.min_stability_margin = env.margin();
  Recorder rec{m, o.return_trajectory, KinematicsData(m), &sol};
  rec.add(env, env.zmp(), env.margin());
  double err = (env.handPosition() - goal).norm();
  Eigen::VectorXd prev_q = env.q();
  auto safe = [&](const StepResult& r, double margin) { return r.stable && r.collision_free && r.margin >= margin; };

  // Stage 1: the learned policy, while its steps stay safe and it makes progress.
  if (policy) {
    Eigen::VectorXd a(n);
    Policy::Workspace ws;
    double best = err;
    int since_best = 0;
    for (int k = 0; k < o.max_policy_steps && err > o.tolerance && since_best < 20; ++k) {
      policy->act(env.state(), a, ws);
      trial = env;
      const StepResult r = trial.step(a);
      if (!safe(r, 0.0)) break;
      prev_q = env.q();
      std::swap(env, trial);
      err = r.distance;
      ++sol.policy_steps;
      rec.add(env, r.zmp_W, r.margin);
      if (err < best - 1e-4) best = err, since_best = 0;
      else ++since_best;
    }
  }

  // Stage 2: damped least squares on the hand position, the null space pulling the CoM towards
  // the polygon's centre. The dynamic ZMP punishes jerks, not positions, so the step is shaped as a
  // velocity change: at most max_velocity_change per joint from the previous step (an acceleration
  // limit), shortened towards "keep the previous velocity" until the step is safe. Taking a
  // fraction `gain` of the correction each step makes the robot decelerate as it converges.
  if (o.refine) {
    KinematicsData data(m);
    Eigen::MatrixXd J(3, n), Jc(3, n);
    Eigen::Vector2d centre = Eigen::Vector2d::Zero();
    for (const auto& v : env.supportPolygon().vertices()) centre += v;
    centre /= static_cast<double>(env.supportPolygon().vertices().size());
    const Eigen::VectorXd lower = m.actuatedLower(), upper = m.actuatedUpper();
    const double bound = env.actionBound();
    Eigen::VectorXd velocity = sol.trajectory.size() >= 2 || sol.policy_steps > 0 ? Eigen::VectorXd(env.q() - prev_q) : Eigen::VectorXd::Zero(n);
    ReachEnv best_env = env;
    IkSolution best_sol = sol;
    double best_err = err;
    int since_best = 0;
    for (int k = 0; k < o.max_refine_steps && best_err > o.tolerance && since_best < o.patience; ++k) {
      forwardKinematics(m, data, m.fullConfiguration(env.q()));
      const Eigen::Vector3d e = goal - endEffectorPosition(m, data, env.hand());
      endEffectorJacobian(m, data, env.hand(), J);
      comJacobian(m, data, Jc);
      // Hand task and balance task stacked: the CoM row's weight grows as the ZMP nears the edge,
      // so near the edge the redundancy goes to pulling the CoM back before reaching further.
      const double w = o.balance_gain * (0.1 + std::max(0.0, (o.slow_margin - env.margin()) / o.slow_margin));
      Eigen::Matrix<double, 5, Eigen::Dynamic> Js(5, n);
      Eigen::Matrix<double, 5, 1> es;
      Eigen::VectorXd desired(n);
      for (int pass = 0; pass < 2; ++pass) {  // the second pass drops joints pinned at a limit
        Js.topRows<3>() = J;
        Js.bottomRows<2>() = w * Jc.topRows<2>();
        es.head<3>() = o.gain * e;
        es.tail<2>() = w * o.gain * (centre - data.com_W.head<2>());
        const Eigen::Matrix<double, 5, 5> A = Js * Js.transpose() + o.damping * o.damping * Eigen::Matrix<double, 5, 5>::Identity();
        desired = Js.transpose() * A.llt().solve(es);
        bool pinned = false;
        for (int a = 0; a < n; ++a)
          if ((env.q()[a] >= upper[a] - 1e-9 && desired[a] > 0) || (env.q()[a] <= lower[a] + 1e-9 && desired[a] < 0)) {
            J.col(a).setZero();
            Jc.col(a).setZero();
            pinned = true;
          }
        if (!pinned) break;
      }
      // Slow down near the polygon's edge, so that braking stays possible (at speed, both going on
      // and stopping can push the ZMP out).
      const double speed_cap = bound * std::clamp(env.margin() / o.slow_margin, 0.2, 1.0);
      const double peak = desired.cwiseAbs().maxCoeff();
      if (!std::isfinite(peak)) break;
      if (peak > speed_cap) desired *= speed_cap / peak;
      const Eigen::VectorXd change = (desired - velocity).cwiseMax(-o.max_velocity_change).cwiseMin(o.max_velocity_change);
      bool accepted = false;
      // Candidates: towards the desired step, keeping the velocity, then braking.
      const double margin_now = env.margin();
      for (int c = 0; c < 6 && !accepted; ++c) {
        static constexpr double kToward[] = {1.0, 0.5, 0.25, 0.0};
        const Eigen::VectorXd step = c < 4 ? Eigen::VectorXd(velocity + kToward[c] * change)
                                           : Eigen::VectorXd(velocity * (c == 4 ? 0.5 : 0.0));
        trial = env;
        const StepResult r = trial.step(step);
        // Inside the margin band (e.g. a start near the edge) a step may not make the margin worse.
        if (!safe(r, 0.0) || (r.margin < o.stability_margin && r.margin < margin_now)) continue;
        prev_q = env.q();
        std::swap(env, trial);
        velocity = env.q() - prev_q;  // what the clamp to the limits actually allowed
        err = r.distance;
        ++sol.refine_steps;
        rec.add(env, r.zmp_W, r.margin);
        accepted = true;
      }
      if (!accepted) break;
      if (err < best_err - 1e-6) {
        best_err = err;
        best_env = env;
        best_sol = sol;
        since_best = 0;
      } else {
        ++since_best;
      }
    }
    // End on the best configuration reached (later steps may have overshot).
    env = best_env;
    sol = std::move(best_sol);
    err = best_err;
  }

  // The stop: holding the final configuration for one period decelerates to rest; it must be safe
  // too, or the answer does not count as reached.
  trial = env;
  const StepResult stop = trial.step(Eigen::VectorXd::Zero(n));
  sol.min_stability_margin = std::min(sol.min_stability_margin, stop.margin);
  const bool stop_safe = stop.stable && stop.collision_free;
  sol.q_final = env.q();
  sol.final_error = err;
  sol.status = (err <= o.tolerance && stop_safe) ? IkStatus::kReached : IkStatus::kNotReached;
  if (sol.min_collision_distance > 1e8) sol.min_collision_distance = 0.0;
  return sol;
}

}  // namespace poise
