#include "deploy/ik_convert.h"

#include <cmath>
#include <cstdio>
#include <set>

#include "common/kinematics.h"

namespace poise::ikrpc {
namespace {

namespace v1 = poise::ik::v1;

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

// A request string in a message: quoted, cut to 64 characters, control bytes escaped.
std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (size_t i = 0; i < s.size() && i < 64; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f || c == '"' || c == '\\') {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\x%02x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > 64) out += "...";
  return out + "\"";
}

// nullptr when finite, else " is NaN" / " is infinite".
const char* nonFinite(double v) {
  if (std::isnan(v)) return " is NaN";
  if (std::isinf(v)) return " is infinite";
  return nullptr;
}

std::string knownHands(const RobotModel& m) {
  std::string s;
  for (const auto& e : m.end_effectors) s += (s.empty() ? "" : ", ") + e.name;
  return s;
}

Status checkJoint(const RobotModel& m, int a, double v, const std::string& field) {
  if (const char* nf = nonFinite(v)) return invalidArgument(field + nf);
  const JointInfo& j = m.joints[m.actuated[a]];
  if (v < j.lower || v > j.upper)
    return invalidArgument(field + " (" + j.name + ") " + num(v) + " outside the joint limits [" + num(j.lower) + ", " + num(j.upper) + "]");
  return Status::Ok();
}

Result<Eigen::VectorXd> startFromProto(const v1::SolveRequest& r, const RobotModel& m, const std::string& p) {
  const int n = m.numActuated();
  Eigen::VectorXd q = m.actuatedConfiguration(m.q_nominal);
  if (!r.has_start()) return q;
  const v1::Configuration& s = r.start();
  if (s.positions_size() > 0 && s.joints_size() > 0)
    return invalidArgument(p + "start has both positions and joints; give one of them");
  if (s.positions_size() > 0) {
    if (s.positions_size() != n)
      return invalidArgument(p + "start.positions has " + std::to_string(s.positions_size()) + " values, expected " + std::to_string(n));
    for (int a = 0; a < n; ++a) {
      POISE_RETURN_IF_ERROR(checkJoint(m, a, s.positions(a), p + "start.positions[" + std::to_string(a) + "]"));
      q[a] = s.positions(a);
    }
    return q;
  }
  if (s.joints_size() > n)
    return invalidArgument(p + "start.joints has " + std::to_string(s.joints_size()) + " entries, at most " + std::to_string(n));
  std::set<int> seen;
  for (int i = 0; i < s.joints_size(); ++i) {
    const std::string field = p + "start.joints[" + std::to_string(i) + "]";
    const v1::JointValue& jv = s.joints(i);
    if (jv.name().empty()) return invalidArgument(field + ".name is empty");
    int a = -1;
    for (int k = 0; k < n; ++k)
      if (m.joints[m.actuated[k]].name == jv.name()) a = k;
    if (a < 0) {
      std::string known;
      for (int k = 0; k < n; ++k) known += (k ? ", " : "") + m.joints[m.actuated[k]].name;
      return invalidArgument(field + ".name " + quoted(jv.name()) + " is not an actuated joint (actuated: " + known + ")");
    }
    if (!seen.insert(a).second) return invalidArgument(field + ".name " + quoted(jv.name()) + " given twice");
    POISE_RETURN_IF_ERROR(checkJoint(m, a, jv.position(), field + ".position"));
    q[a] = jv.position();
  }
  return q;
}

}  // namespace

double handReach(const RobotModel& m, int ee) {
  double len = m.end_effectors[ee].p_L_tip.norm();
  for (int l = m.end_effectors[ee].link; l >= 0 && m.links[l].parent >= 0; l = m.links[l].parent) len += m.links[l].X_parent_joint.p.norm();
  return len;
}

Result<IkQuery> queryFromProto(const v1::SolveRequest& r, const IkSolver& solver, const std::string& p) {
  const RobotModel& m = solver.model();
  IkQuery q;
  // Hand.
  if (r.hand().empty()) return invalidArgument(p + "hand is missing (known: " + knownHands(m) + ")");
  if (m.findEndEffector(r.hand()) < 0) return invalidArgument(p + "hand " + quoted(r.hand()) + " unknown (known: " + knownHands(m) + ")");
  q.hand = r.hand();
  // Goal.
  if (!r.has_goal()) return invalidArgument(p + "goal is missing (x, y, z in m, frame W)");
  const double g[3] = {r.goal().x(), r.goal().y(), r.goal().z()};
  for (int k = 0; k < 3; ++k) {
    if (const char* nf = nonFinite(g[k])) return invalidArgument(p + "goal." + "xyz"[k] + nf);
    q.p_W_goal[k] = g[k];
  }
  // Start.
  auto start = startFromProto(r, m, p);
  if (!start.ok()) return start.status();
  q.q_start = std::move(start).value();
  // Options.
  IkOptions& o = q.options;
  if (r.has_tolerance()) {
    const double t = r.tolerance();
    if (const char* nf = nonFinite(t)) return invalidArgument(p + "tolerance" + nf);
    if (!(t >= kMinTolerance && t <= kMaxTolerance))
      return invalidArgument(p + "tolerance " + num(t) + " must be in [" + num(kMinTolerance) + ", " + num(kMaxTolerance) + "] m");
    o.tolerance = t;
  }
  if (r.has_max_policy_steps()) {
    if (r.max_policy_steps() < 0 || r.max_policy_steps() > kMaxStageSteps)
      return invalidArgument(p + "max_policy_steps " + std::to_string(r.max_policy_steps()) + " must be in [0, " + std::to_string(kMaxStageSteps) + "]");
    o.max_policy_steps = r.max_policy_steps();
  }
  if (r.has_max_refine_steps()) {
    if (r.max_refine_steps() < 0 || r.max_refine_steps() > kMaxStageSteps)
      return invalidArgument(p + "max_refine_steps " + std::to_string(r.max_refine_steps()) + " must be in [0, " + std::to_string(kMaxStageSteps) + "]");
    o.max_refine_steps = r.max_refine_steps();
  }
  if (r.has_refine()) o.refine = r.refine();
  if (r.has_return_trajectory()) o.return_trajectory = r.return_trajectory();
  if (r.has_use_policy()) o.use_policy = r.use_policy();
  if (r.has_policy_first()) o.policy_first = r.policy_first();
  // What the solver checks beyond the wire (reach, ...), with the same prefix.
  const Status st = solver.validate(q.hand, q.q_start, q.p_W_goal, o);
  if (!st.ok()) return Status(st.code(), p + st.message());
  return q;
}

Status checkBatchSize(const v1::SolveBatchRequest& r, int max_batch) {
  if (r.queries_size() == 0) return invalidArgument("queries is empty");
  if (r.queries_size() > max_batch)
    return invalidArgument("batch has " + std::to_string(r.queries_size()) + " queries, max " + std::to_string(max_batch));
  return Status::Ok();
}

void solutionToProto(const IkSolution& s, const IkSolver& solver, const IkQuery& query, double solve_time_ms, v1::SolveResponse* out) {
  const RobotModel& m = solver.model();
  out->set_status(s.status == IkStatus::kReached ? v1::REACHED : v1::NOT_REACHED);
  if (s.status != IkStatus::kReached) {
    std::string why = "best error " + num(s.final_error * 1000.0) + " mm, tolerance " + num(query.options.tolerance * 1000.0) + " mm";
    // Nothing ran: say which option left no route, not only that the hand stayed where it was.
    const bool has_policy = query.options.use_policy && solver.policyFor(query.hand) != nullptr;
    if (s.policy_steps == 0 && s.refine_steps == 0 && !query.options.refine && !has_policy)
      why += query.options.use_policy ? "; nothing ran: refine is false and no policy is served for the " + query.hand + " hand"
                                      : "; nothing ran: refine and use_policy are both false";
    out->set_message(why);
  }
  out->mutable_q_final()->Assign(s.q_final.data(), s.q_final.data() + s.q_final.size());
  out->mutable_trajectory()->Reserve(static_cast<int>(s.trajectory.size()));
  for (const Eigen::VectorXd& q : s.trajectory) out->add_trajectory()->mutable_positions()->Assign(q.data(), q.data() + q.size());
  for (const Eigen::Vector3d& h : s.hand_path) {
    v1::Vector3* v = out->add_hand_path();
    v->set_x(h.x()), v->set_y(h.y()), v->set_z(h.z());
  }
  for (const Eigen::Vector2d& z : s.zmp_path) {
    v1::Vector2* v = out->add_zmp_path();
    v->set_x(z.x()), v->set_y(z.y());
  }
  out->set_min_stability_margin(s.min_stability_margin);
  out->set_min_collision_distance(s.min_collision_distance);
  out->set_final_error(s.final_error);
  out->set_policy_steps(s.policy_steps);
  out->set_refine_steps(s.refine_steps);
  out->set_steps(s.policy_steps + s.refine_steps);
  out->set_policy_version(s.policy_version);
  out->set_solve_time_ms(solve_time_ms);
  if (s.q_final.size() == m.numActuated()) {
    KinematicsData data(m);
    forwardKinematics(m, data, m.fullConfiguration(s.q_final));
    const Eigen::Vector3d h = endEffectorPosition(m, data, m.findEndEffector(query.hand));
    out->mutable_hand_final()->set_x(h.x());
    out->mutable_hand_final()->set_y(h.y());
    out->mutable_hand_final()->set_z(h.z());
  }
}

void modelInfoToProto(const IkSolver& solver, const EnvConfig& env, const ServedPolicy& policy, int max_batch, uint64_t reloads,
                      v1::GetModelInfoResponse* out) {
  const RobotModel& m = solver.model();
  out->set_robot_name(m.name);
  out->set_robot_fingerprint(m.fingerprint);
  for (int a = 0; a < m.numActuated(); ++a) {
    const JointInfo& j = m.joints[m.actuated[a]];
    v1::JointLimits* l = out->add_actuated_joints();
    l->set_name(j.name);
    l->set_lower(j.lower);
    l->set_upper(j.upper);
    l->set_velocity_limit(j.velocity_limit);
    l->set_nominal(m.q_nominal[m.actuated[a]]);
  }
  for (int e = 0; e < static_cast<int>(m.end_effectors.size()); ++e) {
    v1::EndEffectorInfo* info = out->add_end_effectors();
    info->set_name(m.end_effectors[e].name);
    info->set_reach_radius(handReach(m, e));
    const Policy* p = solver.policyFor(m.end_effectors[e].name);
    info->set_has_policy(p != nullptr);
    info->set_policy_version(p ? p->meta().version : 0);
  }
  if (policy.present) {
    out->set_policy_version(policy.meta.version);
    out->set_policy_fingerprint(policy.wire_fingerprint);
    out->set_policy_checksum(policy.checksum);
    out->set_policy_hand(policy.meta.hand);
    out->set_policy_preset(policy.meta.preset);
    out->set_policy_source(policy.source);
  }
  out->set_action_bound(env.action_bound);
  out->set_control_period_s(env.control_period);
  out->set_min_tolerance(kMinTolerance);
  out->set_max_tolerance(kMaxTolerance);
  out->set_max_batch(max_batch);
  out->set_policy_reloads(reloads);
  out->set_frame("W: centre of the right sole, x forward, y left, z up; metres, radians");
}

grpc::Status toGrpcStatus(const Status& st) {
  grpc::StatusCode code = grpc::StatusCode::INTERNAL;
  switch (st.code()) {
    case StatusCode::kOk: return grpc::Status::OK;
    case StatusCode::kInvalidArgument: code = grpc::StatusCode::INVALID_ARGUMENT; break;
    case StatusCode::kNotFound: code = grpc::StatusCode::NOT_FOUND; break;
    case StatusCode::kFailedPrecondition: code = grpc::StatusCode::FAILED_PRECONDITION; break;
    case StatusCode::kDataLoss: code = grpc::StatusCode::DATA_LOSS; break;
    case StatusCode::kInternal: code = grpc::StatusCode::INTERNAL; break;
    case StatusCode::kDeadlineExceeded: code = grpc::StatusCode::DEADLINE_EXCEEDED; break;
    case StatusCode::kCancelled: code = grpc::StatusCode::CANCELLED; break;
    case StatusCode::kUnavailable: code = grpc::StatusCode::UNAVAILABLE; break;
  }
  return grpc::Status(code, st.message());
}

}  // namespace poise::ikrpc
