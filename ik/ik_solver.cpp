#include "ik/ik_solver.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

#include "actor/safety_shield.h"
#include "common/kinematics.h"
#include "common/self_collision.h"

namespace poise {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The caller's deadline (none by default, and then the answer is deterministic), one per solve().
// Every check stands where a passed deadline cuts work that would otherwise go on, so `hit` says
// that the answer is short of what the solver would have done (IkSolution::stopped_at_deadline).
struct Deadline {
  std::chrono::steady_clock::time_point at;
  bool hit = false;
  bool passed() {
    if (!hit && at != std::chrono::steady_clock::time_point::max() && std::chrono::steady_clock::now() >= at) hit = true;
    return hit;
  }
};

// Length of the kinematic chain from the root to the end effector's tip (joint offsets + tip).
double chainLength(const RobotModel& m, int ee) {
  double len = m.end_effectors[ee].p_L_tip.norm();
  for (int l = m.end_effectors[ee].link; l >= 0 && m.links[l].parent >= 0; l = m.links[l].parent) len += m.links[l].X_parent_joint.p.norm();
  return len;
}

// Small dense QP by ADMM (the OSQP iteration): min 0.5 x'Hx + g'x  s.t.  lo <= A x <= hi.
// Thirteen variables and a few dozen rows: one 13x13 Cholesky, then cheap iterations. Answers are
// approximate (a fixed iteration count); every step built from them is checked exactly, so the QP
// only has to point the right way. Per-thread workspace.
struct SmallQp {
  Eigen::MatrixXd K, K_inv;
  Eigen::LLT<Eigen::MatrixXd> llt;
  Eigen::VectorXd x, z, y, rho, xt, zt, rhs;

  // `step_bound`: the bound on |x_i| that the first n (identity) rows carry besides the joint limits.
  const Eigen::VectorXd& solve(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::MatrixXd& A,
                               const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, int iterations, double step_bound) {
    const int n = static_cast<int>(H.rows()), m = static_cast<int>(A.rows());  // rows 0..n-1 are the identity (the box)
    constexpr double kSigma = 1e-8, kAlpha = 1.6;
    // The unconstrained minimiser is exact and often feasible: take it when it is.
    K = H;
    K.diagonal().array() += kSigma;
    x = -K.llt().solve(g);
    zt.noalias() = A * x;
    if (((zt - lo).array() >= 0.0).all() && ((hi - zt).array() >= 0.0).all()) return x;
    // Far from the goal the step bound is what binds: when every row admits x = 0 (lo <= 0 <= hi),
    // the unconstrained direction shortened until it fits is feasible; take it unless something
    // other than the step bound shortens it more than twice.
    if ((lo.array() <= 0.0).all() && (hi.array() >= 0.0).all()) {
      double t = 1.0, t_box = 1.0;
      for (int i = 0; i < m; ++i) {
        const double ti = zt[i] > hi[i] ? hi[i] / zt[i] : (zt[i] < lo[i] ? lo[i] / zt[i] : 1.0);
        t = std::min(t, ti);
        if (i < n) t_box = std::min(t_box, step_bound / std::max(1e-12, std::abs(x[i])));
      }
      if (t >= 0.5 * t_box) return x *= t;
    }
    const double scale = std::max(1e-6, H.diagonal().mean());
    rho = Eigen::VectorXd::Constant(m, 0.5 * scale);
    K.noalias() += A.transpose() * rho.asDiagonal() * A;
    // An explicit inverse: one 13x13 product per iteration is cheaper than two triangular solves.
    llt.compute(K);
    K_inv = llt.solve(Eigen::MatrixXd::Identity(n, n));
    z = zt.cwiseMax(lo).cwiseMin(hi);
    y = Eigen::VectorXd::Zero(m);
    for (int it = 0; it < iterations; ++it) {
      rhs = kSigma * x - g;
      rhs.noalias() += A.transpose() * (rho.cwiseProduct(z) - y);
      xt.noalias() = K_inv * rhs;
      zt.noalias() = A * xt;
      x = kAlpha * xt + (1.0 - kAlpha) * x;
      zt = kAlpha * zt + (1.0 - kAlpha) * z;
      const Eigen::VectorXd z_new = (zt + y.cwiseQuotient(rho)).cwiseMax(lo).cwiseMin(hi);
      y += rho.cwiseProduct(zt - z_new);
      z = z_new;
    }
    return x;
  }
};

// One planned path point: an actuated configuration at rest and its static (CoM projection) margin.
struct PathPoint {
  Eigen::VectorXd q;
  double margin = 0.0;
  double error = 0.0;      // task error here (m for the hand, rad for a posture)
  double com_speed = 0.0;  // |d com_xy / d s| along the segment that starts here (m per rad of inf-norm)
};

// Per-solve workspace and the pieces of the method. Never shared between threads.
struct Planner {
  const RobotModel& m;
  const IkOptions& o;
  Deadline& deadline;
  const SupportPolygon& polygon;
  int hand;
  Eigen::Vector3d goal;
  KinematicsData data;
  SmallQp qp;
  Eigen::MatrixXd J_W_hand, J_W_com, J_a, J_b, H, A;
  Eigen::VectorXd lower, upper, g, lo, hi;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> edge_normal;  // inward unit normals
  std::vector<double> edge_offset;           // n . p - offset = signed distance to the edge's line

  Planner(const RobotModel& model, const IkOptions& options, Deadline& dl, const SupportPolygon& poly, int ee, const Eigen::Vector3d& p_W_goal)
      : m(model), o(options), deadline(dl), polygon(poly), hand(ee), goal(p_W_goal), data(model) {
    const int n = m.numActuated();
    J_W_hand.resize(3, n);
    J_W_com.resize(3, n);
    J_a.resize(3, n);
    J_b.resize(3, n);
    lower = m.actuatedLower();
    upper = m.actuatedUpper();
    const auto& v = polygon.vertices();
    for (const auto& p : v) centre += p;
    centre /= static_cast<double>(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
      const Eigen::Vector2d d = (v[(i + 1) % v.size()] - v[i]).normalized();
      const Eigen::Vector2d nrm(-d.y(), d.x());  // left of a CCW edge is inside
      edge_normal.push_back(nrm);
      edge_offset.push_back(nrm.dot(v[i]));
    }
  }

  double staticMargin() const { return polygon.signedDistance(data.com_W.head<2>()); }

  void load(const Eigen::VectorXd& q) { forwardKinematics(m, data, m.fullConfiguration(q)); }

  // A static path from q0 (at rest) towards the goal: each point is a QP step on the linearised
  // hand task, inside the joint limits, with the CoM projection kept `margin` inside every polygon
  // edge (a point that starts closer must move out, a few millimetres per point) and near capsule
  // pairs kept apart; each point is then checked exactly (CoM margin, capsules) and halved until
  // it passes. Ends at the tolerance / 10, on a stall, or after max_path_iterations.
  // With `posture` set, the task is that joint configuration instead of the hand goal (a detour
  // for restarts); the error is then the joint distance, and the path ends 0.02 rad from it.
  std::vector<PathPoint> plan(const Eigen::VectorXd& q0, double margin, double* final_error, const Eigen::VectorXd* posture = nullptr) {
    const int n = m.numActuated();
    std::vector<PathPoint> path;
    load(q0);
    auto taskError = [&](const Eigen::VectorXd& qq) {  // at the configuration loaded last
      return posture ? (*posture - qq).norm() : (goal - endEffectorPosition(m, data, hand)).norm();
    };
    path.push_back({q0, staticMargin(), taskError(q0), 0.0});
    Eigen::VectorXd q = q0, dq(n), q_try(n);
    const double done_below = posture ? 0.02 : 0.1 * o.tolerance;
    double err = path[0].error, best = err;
    int since_best = 0;
    // A detour only has to get somewhere else, not all the way: 30 points of at most max_path_step.
    const int max_it = posture ? std::min(o.max_path_iterations, 30) : o.max_path_iterations;
    for (int it = 0; it < max_it && err > done_below && since_best < o.patience && !deadline.passed(); ++it) {
      // `data` holds q here: loaded before the loop, then by the accepted check below.
      const Eigen::Vector3d e_W = goal - endEffectorPosition(m, data, hand);
      endEffectorJacobian(m, data, hand, J_W_hand);
      comJacobian(m, data, J_W_com);
      const double margin_now = staticMargin();
      // Objective: hand task (a trust-region slice of the error), damping, and a weak pull of the
      // CoM towards the polygon's centre (uses the redundancy to buy balance margin).
      const Eigen::Vector3d e_step = o.gain * e_W * std::min(1.0, 0.05 / std::max(1e-12, e_W.norm()));
      const Eigen::Vector2d c_W = data.com_W.head<2>();
      const Eigen::Vector2d pull = 0.2 * (centre - c_W);
      const auto Jc = J_W_com.topRows<2>();
      // The pull fades with the hand error squared, so that it never outweighs the last millimetre.
      const double w_pull = o.balance_gain * std::pow(std::min(1.0, e_W.norm() / 0.02), 2);
      H.noalias() = J_W_hand.transpose() * J_W_hand;
      H.noalias() += w_pull * (Jc.transpose() * Jc);
      H.diagonal().array() += o.damping * o.damping;
      g.noalias() = -(J_W_hand.transpose() * e_step);
      g.noalias() -= w_pull * (Jc.transpose() * pull);
      if (posture) {  // joint-space task, scaled like the hand task (J entries are ~0.1-0.3 m/rad)
        H.setIdentity();
        H *= 0.04;
        H.noalias() += w_pull * (Jc.transpose() * Jc);
        g = -0.04 * (*posture - q) - w_pull * (Jc.transpose() * pull);
      }
      // Rows: joint box (limits, path step), the near polygon edges, the near capsule pairs.
      std::vector<int> edges;
      for (size_t j = 0; j < edge_normal.size(); ++j)
        if (edge_normal[j].dot(c_W) - edge_offset[j] < margin + 0.03) edges.push_back(static_cast<int>(j));
      std::vector<std::pair<int, int>> near_pairs;
      collisionFree(m, data, {}, 0.0);  // fills the capsule end points and bounding spheres in W
      const double near = o.collision_clearance + 0.02;
      for (const auto& [i, j] : m.dynamic_collision_pairs) {
        if (boundingSpheresApart(data, i, j, near)) continue;
        if (capsulePairDistance(m, data, i, j) < near) near_pairs.emplace_back(i, j);
      }
      const int rows = n + static_cast<int>(edges.size() + near_pairs.size());
      A.setZero(rows, n);
      lo.resize(rows);
      hi.resize(rows);
      A.topRows(n).setIdentity();
      lo.head(n) = (lower - q).cwiseMax(-o.max_path_step);
      hi.head(n) = (upper - q).cwiseMin(o.max_path_step);
      int r = n;
      for (int j : edges) {
        const double d = edge_normal[j].dot(c_W) - edge_offset[j];
        A.row(r) = edge_normal[j].transpose() * Jc;
        // 2 mm above the exact check's margin (the CoM is not linear); inside the band: move out by up to 3 mm per point.
        lo[r] = std::min(margin + 0.002, d + 0.003) - d;
        hi[r++] = kInf;
      }
      for (const auto& pr : near_pairs) {
        const Capsule &ca = m.capsules[pr.first], &cb = m.capsules[pr.second];
        Eigen::Vector3d pa, pb;
        segmentSegmentClosestPoints(data.capsule_a_W[pr.first], data.capsule_b_W[pr.first], data.capsule_a_W[pr.second],
                                    data.capsule_b_W[pr.second], &pa, &pb);
        const double d = (pa - pb).norm() - ca.radius - cb.radius;
        const Eigen::Vector3d u = (pa - pb).norm() > 1e-9 ? Eigen::Vector3d((pa - pb).normalized()) : Eigen::Vector3d::UnitZ();
        pointJacobian(m, data, ca.link, pa, J_a);
        pointJacobian(m, data, cb.link, pb, J_b);
        A.row(r) = u.transpose() * (J_a - J_b);
        // A velocity damper: close at most half the gap above the clearance per point, move out below it.
        lo[r] = d >= o.collision_clearance ? -0.5 * (d - o.collision_clearance) : 0.5 * (o.collision_clearance - d);
        hi[r++] = kInf;
      }
      dq = qp.solve(H, g, A, lo, hi, o.qp_iterations, o.max_path_step);
      if (!dq.allFinite()) break;
      // Exact checks at the new point; halve the step until they pass.
      bool accepted = false;
      for (int h = 0; h < 4 && !accepted; ++h, dq *= 0.5) {
        q_try = (q + dq).cwiseMax(lower).cwiseMin(upper);
        load(q_try);
        const double mg = staticMargin();
        if (mg < std::min(margin, margin_now) - 1e-4 || mg < 0.0) continue;
        if (!collisionFree(m, data, m.dynamic_collision_pairs, o.collision_clearance)) continue;
        const double e_try = taskError(q_try);
        if (e_try > err + (posture ? 1e-2 : 1e-3)) continue;  // the linearisation went wrong
        accepted = true;
        // CoM sensitivity along the segment (Jacobian at its start), for the time scaling.
        const double len = (q_try - q).cwiseAbs().maxCoeff();
        path.back().com_speed = len > 0.0 ? (Jc * (q_try - q)).norm() / len : 0.0;
        q = q_try;
        err = e_try;
        path.push_back({q, mg, err, 0.0});
      }
      if (!accepted) break;
      // Progress means a new best by more than 1% (or 1 um): sliding along a limit towards an
      // unreachable goal is a stall too.
      if (err < best - std::max(1e-6, 0.01 * best)) best = err, since_best = 0;
      else ++since_best;
    }
    // Drop the tail after the best point (later points did not help).
    size_t best_k = 0;
    for (size_t k = 1; k < path.size(); ++k)
      if (path[k].error < path[best_k].error - 1e-9) best_k = k;
    path.resize(best_k + 1);
    path.back().com_speed = 0.0;
    *final_error = path.back().error;
    return path;
  }
};

// Time scaling of a static path: the arc length (inf-norm, so a step of length v moves no joint by
// more than v) runs a trapezoid-like profile with per-segment acceleration limits chosen from the
// static margin: the dynamic ZMP moves about (z_com / g) * CoM acceleration away from the CoM
// projection, so where the margin is small the robot speeds up and slows down gently. A backward pass
// makes braking to rest at the end always possible. Returns the configurations, one per control
// period (the path's last point reached exactly, the last step slow enough to stop in one period).
std::vector<Eigen::VectorXd> timeScale(const std::vector<PathPoint>& path, const IkOptions& o, double v_max, double z_com,
                                       double dt, double scale, int max_steps) {
  std::vector<Eigen::VectorXd> out;
  const size_t K = path.size();
  if (K < 2) return out;
  std::vector<double> s(K, 0.0), a(K, 0.0), vb(K, 0.0);
  for (size_t k = 0; k + 1 < K; ++k) {
    s[k + 1] = s[k] + (path[k + 1].q - path[k].q).cwiseAbs().maxCoeff();
    const double mg = std::max(0.0, std::min(path[k].margin, path[k + 1].margin));
    // ZMP shift of accelerating by a (rad per period^2) along this segment: ~ z * com_speed * a / (g dt^2).
    const double per_a = z_com * path[k].com_speed / (kGravity * dt * dt);
    const double a_zmp = per_a > 1e-9 ? 0.5 * mg / per_a : kInf;
    a[k] = scale * std::clamp(a_zmp, o.min_velocity_change, o.max_velocity_change);
  }
  const double S = s[K - 1];
  if (S <= 0.0) return out;
  v_max *= scale;
  // Discrete braking with deceleration a covers v + (v - a) + ... ~ v^2 / (2a) + v / 2.
  auto brake_v = [](double a_, double dist) { return -0.5 * a_ + std::sqrt(0.25 * a_ * a_ + 2.0 * a_ * std::max(0.0, dist)); };
  vb[K - 1] = 0.0;
  for (size_t k = K - 1; k-- > 0;) {
    const double len = s[k + 1] - s[k];
    const double from_next = brake_v(a[k], len + (vb[k + 1] * vb[k + 1]) / (2.0 * a[k]));
    vb[k] = std::min(v_max, from_next);
  }
  double sigma = 0.0, v = 0.0;
  size_t seg = 0;
  auto at = [&](double sg) {
    while (seg + 2 < K && s[seg + 1] <= sg) ++seg;
    const double len = s[seg + 1] - s[seg];
    const double t = len > 0 ? std::clamp((sg - s[seg]) / len, 0.0, 1.0) : 1.0;
    return Eigen::VectorXd(path[seg].q + t * (path[seg + 1].q - path[seg].q));
  };
  out.push_back(path[0].q);
  while (sigma < S - 1e-12) {
    if (static_cast<int>(out.size()) > max_steps) return {};
    size_t k = seg;
    while (k + 2 < K && s[k + 1] <= sigma) ++k;
    const double ak = a[k];
    // Fastest speed from which braking to rest at the end stays possible (within this segment's limit and the next point's).
    const double rem_seg = s[k + 1] - sigma;
    const double v_allow = std::min(v_max, brake_v(ak, rem_seg + (vb[k + 1] * vb[k + 1]) / (2.0 * ak)));
    double v_next = std::min(v + ak, v_allow);
    v_next = std::max(v_next, std::max(0.0, v - ak));  // deceleration limit (the profile may ask to brake harder)
    v_next = std::max(v_next, std::min(1e-5, S - sigma));  // never stall on rounding
    sigma = std::min(S, sigma + v_next);
    v = v_next;
    out.push_back(sigma >= S ? path[K - 1].q : at(sigma));
  }
  return out;
}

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
  if (!(o.max_velocity_change > 0.0 && o.max_velocity_change <= 1.0)) return invalidArgument("max_velocity_change: must be in (0, 1] rad");
  if (!(o.min_velocity_change > 0.0 && o.min_velocity_change <= o.max_velocity_change))
    return invalidArgument("min_velocity_change: must be in (0, max_velocity_change]");
  if (!(o.max_path_step > 0.0 && o.max_path_step <= 1.0)) return invalidArgument("max_path_step: must be in (0, 1] rad");
  if (!(o.damping >= 0.0 && o.damping < 1.0)) return invalidArgument("damping: must be in [0, 1) m");
  if (!(o.gain > 0.0 && o.gain <= 1.0)) return invalidArgument("gain: must be in (0, 1]");
  if (!(o.balance_gain >= 0.0 && o.balance_gain <= 100.0)) return invalidArgument("balance_gain: must be in [0, 100]");
  if (!(o.collision_clearance >= 0.0 && o.collision_clearance < 0.05)) return invalidArgument("collision_clearance: must be in [0, 0.05) m");
  if (o.max_path_iterations < 0 || o.max_path_iterations > 10000) return invalidArgument("max_path_iterations: must be in [0, 10000]");
  if (o.qp_iterations < 1 || o.qp_iterations > 10000) return invalidArgument("qp_iterations: must be in [1, 10000]");
  if (o.patience < 1) return invalidArgument("patience: must be >= 1");
  if (o.restarts < 0 || o.restarts > 100) return invalidArgument("restarts: must be in [0, 100]");
  if (!(o.policy_handover >= 0.0 && o.policy_handover < 1.0)) return invalidArgument("policy_handover: must be in [0, 1) m");
  return Status::Ok();
}

namespace {

// One attempt at a query, from the start at rest: what it executed and where it ended.
struct Attempt {
  ReachEnv env;
  std::vector<Eigen::VectorXd> traj;  // one configuration per control period, the start first
  std::vector<Eigen::Vector2d> zmps;  // the ZMP of each entry
  double min_margin = 0.0;
  int policy_steps = 0, refine_steps = 0;

  explicit Attempt(const ReachEnv& start) : env(start), traj{start.q()}, zmps{start.zmp()}, min_margin(start.margin()) {}
  double error() const { return (env.handPosition() - env.goal()).norm(); }
};

bool safeStep(const StepResult& r) { return r.stable && r.collision_free; }

// Smallest capsule surface distance over `pairs` and `best`, exact, skipping the pairs whose
// bounding spheres are already farther apart than the smallest distance found.
double minCapsuleDistance(const RobotModel& m, KinematicsData& data, const std::vector<std::pair<int, int>>& pairs, double best) {
  collisionFree(m, data, {}, 0.0);  // fills the capsule end points and bounding spheres in W
  for (const auto& [i, j] : pairs) {
    if (boundingSpheresApart(data, i, j, best)) continue;
    best = std::min(best, segmentSegmentDistance(data.capsule_a_W[i], data.capsule_b_W[i], data.capsule_a_W[j], data.capsule_b_W[j]) -
                              m.capsules[i].radius - m.capsules[j].radius);
  }
  return best;
}

// Runs the steps qs[k-1] -> qs[k] (qs[0] is the current configuration) on a copy of the attempt's
// environment, then one zero step (the stop); commits them (and the stop, if add_stop) only if
// every one is safe.
bool execute(Attempt& at, const std::vector<Eigen::VectorXd>& qs, bool add_stop) {
  ReachEnv trial = at.env;
  std::vector<Eigen::VectorXd> new_q;
  std::vector<Eigen::Vector2d> new_zmp;
  double mg = at.min_margin;
  for (size_t k = 1; k < qs.size(); ++k) {
    const StepResult r = trial.step(qs[k] - trial.q());
    if (!safeStep(r) || (trial.q() - qs[k]).cwiseAbs().maxCoeff() > 1e-9) return false;
    new_q.push_back(trial.q());
    new_zmp.push_back(r.zmp_W);
    mg = std::min(mg, r.margin);
  }
  ReachEnv stop = trial;
  const StepResult r = stop.step(Eigen::VectorXd::Zero(trial.actionSize()));
  if (!safeStep(r)) return false;
  if (add_stop) {
    trial = std::move(stop);
    new_q.push_back(trial.q());
    new_zmp.push_back(r.zmp_W);
    mg = std::min(mg, r.margin);
  }
  at.env = std::move(trial);
  at.traj.insert(at.traj.end(), new_q.begin(), new_q.end());
  at.zmps.insert(at.zmps.end(), new_zmp.begin(), new_zmp.end());
  at.min_margin = mg;
  return true;
}

// Stage 1: the learned policy, while its steps stay safe and it makes progress; then braking to
// rest (every later stage starts at rest). If braking from its last state is unsafe, an earlier
// state is tried (the policy's configurations are kept, so nothing is re-run).
void runPolicy(Attempt& at, const Policy& policy, const IkOptions& o, const RobotModel& m, Deadline& deadline) {
  const int n = m.numActuated();
  std::vector<Eigen::VectorXd> pq{at.env.q()};
  Eigen::VectorXd act(n);
  Policy::Workspace ws;
  // One-step shield, without its stopping plan: this stage brakes and checks its own rollout
  // (execute() below). With the plan the stage cost 497 against 388 us at p50 (bench_ik (b)),
  // for the same 100% at 1 mm.
  SafetyShield shield({1.0, 0.5, 0.25}, 0);
  // `run` may end one unsafe step past the rollout: only the configurations before it are kept,
  // and execute() replays them.
  ReachEnv run = at.env;
  double err = at.error(), best = err;
  int since_best = 0;
  for (int k = 0; k < o.max_policy_steps && err > o.policy_handover && since_best < o.patience && !deadline.passed(); ++k) {
    policy.act(run.state(), act, ws);
    if (o.policy_shield && !shield.filter(run, act).safe) break;
    const StepResult r = run.step(act);
    if (!safeStep(r)) break;
    pq.push_back(run.q());
    err = r.distance;
    if (err < best - 1e-4) best = err, since_best = 0;
    else ++since_best;
  }
  // Braking: the velocity shrinks by at most max_velocity_change per joint and period.
  const Eigen::VectorXd lower = m.actuatedLower(), upper = m.actuatedUpper();
  for (int K = static_cast<int>(pq.size()) - 1; K > 0; K -= std::max(1, K / 4)) {
    std::vector<Eigen::VectorXd> qs(pq.begin(), pq.begin() + K + 1);
    Eigen::VectorXd v = qs[K] - qs[K - 1];
    for (;;) {
      v -= v.cwiseMax(-o.max_velocity_change).cwiseMin(o.max_velocity_change);
      if (v.cwiseAbs().maxCoeff() < 1e-12) break;
      qs.push_back((qs.back() + v).cwiseMax(lower).cwiseMin(upper));
    }
    if (execute(at, qs, true)) {
      at.policy_steps = static_cast<int>(qs.size());
      return;
    }
  }
}

}  // namespace

Result<IkSolution> IkSolver::solve(const std::string& hand, const Eigen::VectorXd& q_start, const Eigen::Vector3d& goal,
                                   const IkOptions& o) const {
  POISE_RETURN_IF_ERROR(validate(hand, q_start, goal, o));
  const RobotModel& m = *model_;
  const Policy* policy = o.use_policy ? policyFor(hand) : nullptr;
  EnvConfig cfg = env_;
  cfg.hand = hand;
  cfg.max_steps = std::numeric_limits<int>::max() / 2;  // the solver bounds its own steps
  cfg.reach_threshold = o.tolerance;
  cfg.stability_margin = 0.0;
  if (policy) cfg.state = policy->meta().state_layout;
  ReachEnv start(model_, cfg);
  if (!start.isRestingStable(q_start)) return invalidArgument("start: the start configuration is not statically stable and collision-free");
  POISE_RETURN_IF_ERROR(start.resetTo(q_start, goal));

  IkOptions plan_options = o;  // the path keeps at least the environment's own capsule clearance
  plan_options.collision_clearance = std::max(o.collision_clearance, cfg.collision_clearance + 0.001);
  Deadline deadline{o.deadline};
  Planner planner(m, plan_options, deadline, start.supportPolygon(), start.hand(), goal);
  planner.load(q_start);
  const double z_com = 1.3 * planner.data.com_W.z();  // links above the CoM swing the ZMP more
  const double dt = start.config().control_period;

  // Stage 2: plan static paths (QP steps with the CoM kept inside the polygon), time-scale them for
  // the dynamic ZMP, execute on a copy; slower scalings, then other plans, if a step fails. Plans
  // are static and cheap: they are made first (path margins: stability_margin, a third of it, 0),
  // and when none reaches the tolerance, restarts go through detours (a posture path towards the
  // nominal pose, then towards random stable configurations) before the hand path.
  auto refine = [&](Attempt& at) {
    if (!o.refine || at.error() <= o.tolerance || o.max_refine_steps <= 0) return;
    struct Plan {
      std::vector<std::vector<PathPoint>> legs;
      double error;
    };
    std::vector<Plan> plans;
    const double margins[] = {o.stability_margin, o.stability_margin / 3.0, 0.0};
    const double err0 = at.error();
    auto addHandPlans = [&](const Eigen::VectorXd& from, const std::vector<PathPoint>* detour) {
      for (double margin : margins) {
        if (!plans.empty() && deadline.passed()) return false;  // the first plan is made whatever the time
        double e = kInf;
        std::vector<PathPoint> path = planner.plan(from, margin, &e);
        if (e >= err0 - 1e-6 || (path.size() < 2 && !detour)) continue;
        Plan p{{}, e};
        if (detour) p.legs.push_back(*detour);
        if (path.size() >= 2) p.legs.push_back(std::move(path));
        plans.push_back(std::move(p));
        if (e <= o.tolerance) return true;
      }
      return false;
    };
    bool reached = addHandPlans(at.env.q(), nullptr);
    if (!reached && o.restarts > 0) {
      ReachEnv sampler = start;  // its own generator (seeded by the env config): deterministic per query
      Eigen::VectorXd via = m.actuatedConfiguration(m.q_nominal);
      for (int r = 0; r < o.restarts && !reached && !deadline.passed(); ++r) {
        if (r > 0 && !sampler.sampleRestingConfiguration(&via).ok()) break;
        double e = kInf;
        const std::vector<PathPoint> detour = planner.plan(at.env.q(), o.stability_margin / 3.0, &e, &via);
        if (detour.size() < 2) continue;
        reached = addHandPlans(detour.back().q, &detour);
      }
    }
    std::stable_sort(plans.begin(), plans.end(), [&](const Plan& a, const Plan& b) {
      const bool ra = a.error <= o.tolerance, rb = b.error <= o.tolerance;
      return ra != rb ? ra : (!ra && a.error < b.error);
    });
    // Executing a plan that fails costs up to four slower retimings: the best few plans only (an
    // unreachable goal otherwise tries every partial plan).
    if (plans.size() > 4) plans.resize(4);
    for (const Plan& plan : plans) {
      Attempt saved = at;
      bool ok = true;
      int steps = 0;
      for (size_t l = 0; l < plan.legs.size() && ok; ++l) {
        ok = false;
        for (double scale = 1.0; scale >= 0.12 && !ok; scale *= 0.5) {
          const std::vector<Eigen::VectorXd> qs = timeScale(plan.legs[l], o, at.env.actionBound(), z_com, dt, scale, o.max_refine_steps - steps);
          if (qs.empty()) break;  // too slow for the step budget
          ok = execute(at, qs, l + 1 < plan.legs.size());  // a detour ends with the stop, so the next leg starts at rest
          if (ok) steps += static_cast<int>(qs.size()) - (l + 1 < plan.legs.size() ? 0 : 1);
        }
      }
      if (ok) {
        at.refine_steps = steps;
        return;
      }
      at = std::move(saved);
    }
  };

  // Two routes when a policy is there: policy then refinement, and refinement alone from the start
  // (the policy's rollout may lead into a corner the refinement cannot leave, and the other way
  // round). The second runs only when the first misses; the better answer is returned.
  const bool with_policy = policy && o.max_policy_steps > 0;
  auto attempt = [&](bool use) {
    Attempt at(start);
    if (use) runPolicy(at, *policy, o, m, deadline);
    refine(at);
    return at;
  };
  const bool policy_first = with_policy && (o.policy_first || !o.refine);
  Attempt best = attempt(policy_first);
  if (with_policy && o.refine && best.error() > o.tolerance && !deadline.passed()) {
    Attempt other = attempt(!policy_first);
    if (other.error() < best.error()) best = std::move(other);
  }

  // The stop: one zero step from the final configuration (checked by every stage, and again here).
  IkSolution sol;
  sol.policy_version = policy ? policy->meta().version : 0;
  sol.policy_steps = best.policy_steps;
  sol.refine_steps = best.refine_steps;
  ReachEnv stop_env = best.env;
  const StepResult stop = stop_env.step(Eigen::VectorXd::Zero(m.numActuated()));
  sol.q_final = best.env.q();
  sol.final_error = best.error();
  sol.status = (sol.final_error <= o.tolerance && safeStep(stop)) ? IkStatus::kReached : IkStatus::kNotReached;
  sol.stopped_at_deadline = deadline.hit;
  sol.min_stability_margin = std::min(best.min_margin, stop.margin);
  // Collision distances over the whole trajectory (static pairs once, dynamic pairs per configuration).
  KinematicsData data(m);
  double min_dist = kInf;
  for (size_t k = 0; k < best.traj.size(); ++k) {
    forwardKinematics(m, data, m.fullConfiguration(best.traj[k]));
    min_dist = minCapsuleDistance(m, data, k == 0 ? m.collision_pairs : m.dynamic_collision_pairs, min_dist);
    if (o.return_trajectory) sol.hand_path.push_back(endEffectorPosition(m, data, best.env.hand()));
  }
  sol.min_collision_distance = min_dist < 1e8 ? min_dist : 0.0;
  if (o.return_trajectory) {
    sol.zmp_path = std::move(best.zmps);
    sol.trajectory = std::move(best.traj);
  }
  return sol;
}

}  // namespace poise
