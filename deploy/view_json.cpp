#include "deploy/view_json.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "common/kinematics.h"
#include "common/self_collision.h"
#include "common/support_polygon.h"

namespace poise::view {
namespace {

namespace v1 = poise::ik::v1;
using json = nlohmann::json;

json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// Row-major 4x4 of a pose, as three.js Matrix4.set() takes it.
json matrix(const Pose& X) {
  json m = json::array();
  for (int r = 0; r < 3; ++r) m.insert(m.end(), {X.R(r, 0), X.R(r, 1), X.R(r, 2), X.p(r)});
  m.insert(m.end(), {0.0, 0.0, 0.0, 1.0});
  return m;
}

// The movable joints the page sets (mimic followers are left to the URDF loader).
json jointValues(const RobotModel& model, const Eigen::VectorXd& q_full) {
  json q = json::object();
  for (int i = 0; i < model.dof(); ++i)
    if (model.joints[i].mimic_of.empty()) q[model.joints[i].name] = q_full[i];
  return q;
}

Result<double> finiteNumber(const json& v, const std::string& field) {
  if (!v.is_number()) return invalidArgument(field + " is not a number");
  const double x = v.get<double>();
  if (!std::isfinite(x)) return invalidArgument(field + " is not a finite number");
  return x;
}

}  // namespace

json modelJson(const RobotModel& model, const v1::GetModelInfoResponse& info) {
  KinematicsData data(model);
  forwardKinematics(model, data, model.q_nominal);
  json out;
  out["robot"] = model.name;
  out["fingerprint"] = fingerprintHex(model.fingerprint);
  out["frame"] = "W: centre of the base sole, x forward, y left, z up; metres, radians";
  out["total_mass"] = model.total_mass;
  out["dof"] = model.dof();
  // The URDF's root link in W: constant while both feet stay planted.
  out["X_W_root"] = matrix(data.X_W_link[0]);
  out["root_link"] = model.links[0].name;
  json links = json::array();
  for (const Link& l : model.links) links.push_back({{"name", l.name}, {"parent", l.parent}, {"joint", l.joint_name}, {"mass", l.mass}});
  out["links"] = links;
  json joints = json::array();
  for (int i = 0; i < model.dof(); ++i) {
    const JointInfo& j = model.joints[i];
    joints.push_back({{"name", j.name}, {"lower", j.lower}, {"upper", j.upper}, {"nominal", model.q_nominal[i]},
                      {"mimic_of", j.mimic_of}});
  }
  out["joints"] = joints;
  json actuated = json::array();
  for (int q_index : model.actuated) actuated.push_back(model.joints[q_index].name);
  out["actuated_joints"] = actuated;
  out["q_nominal"] = jointValues(model, model.q_nominal);
  json hands = json::array();
  for (int e = 0; e < static_cast<int>(model.end_effectors.size()); ++e) {
    const EndEffector& h = model.end_effectors[e];
    hands.push_back({{"name", h.name}, {"link", model.links[h.link].name}, {"p_L_tip", vec(h.p_L_tip)},
                     {"p_W_nominal", vec(endEffectorPosition(model, data, e))}});
  }
  out["hands"] = hands;
  json capsules = json::array();
  for (const Capsule& c : model.capsules)
    capsules.push_back({{"link", model.links[c.link].name}, {"a_L", vec(c.a_L)}, {"b_L", vec(c.b_L)}, {"radius", c.radius}});
  out["capsules"] = capsules;
  json soles = json::array();
  for (int f = 0; f < static_cast<int>(model.feet.size()); ++f) {
    json corners = json::array();
    for (const Eigen::Vector3d& c : soleCorners(model, data, f)) corners.push_back(vec(c));
    soles.push_back({{"name", model.feet[f].name}, {"link", model.links[model.feet[f].link].name}, {"corners_W", corners}});
  }
  out["soles"] = soles;
  json polygon = json::array();
  const SupportPolygon support = SupportPolygon::fromFeet(model, data);
  for (const Eigen::Vector2d& v : support.vertices()) polygon.push_back({v.x(), v.y()});
  out["support_polygon_W"] = polygon;
  out["com_W_nominal"] = vec(data.com_W);
  json served;
  served["robot_name"] = info.robot_name();
  served["robot_fingerprint"] = fingerprintHex(info.robot_fingerprint());
  served["policy_version"] = info.policy_version();
  served["policy_preset"] = info.policy_preset();
  served["policy_hand"] = info.policy_hand();
  served["policy_source"] = info.policy_source();
  served["action_bound"] = info.action_bound();
  served["control_period_s"] = info.control_period_s();
  served["min_tolerance"] = info.min_tolerance();
  served["max_tolerance"] = info.max_tolerance();
  json reach = json::object();
  json has_policy = json::object();
  for (const auto& e : info.end_effectors()) {
    reach[e.name()] = e.reach_radius();
    has_policy[e.name()] = e.has_policy();
  }
  served["reach_radius"] = reach;
  served["has_policy"] = has_policy;  // per hand: whether route "policy" can run
  out["served"] = served;
  return out;
}

Result<v1::SolveRequest> solveRequestFromJson(const json& body) {
  if (!body.is_object()) return invalidArgument("request: expected a JSON object {hand, goal: [x, y, z]}");
  v1::SolveRequest req;
  if (!body.contains("hand") || !body["hand"].is_string() || body["hand"].get<std::string>().empty())
    return invalidArgument("hand: missing or not a string (e.g. \"right\")");
  req.set_hand(body["hand"].get<std::string>());
  if (!body.contains("goal") || !body["goal"].is_array() || body["goal"].size() != 3)
    return invalidArgument("goal: expected [x, y, z] in metres (frame W)");
  double g[3];
  for (int k = 0; k < 3; ++k) {
    auto v = finiteNumber(body["goal"][k], "goal[" + std::to_string(k) + "]");
    if (!v.ok()) return v.status();
    g[k] = *v;
  }
  req.mutable_goal()->set_x(g[0]);
  req.mutable_goal()->set_y(g[1]);
  req.mutable_goal()->set_z(g[2]);
  if (body.contains("tolerance")) {
    auto t = finiteNumber(body["tolerance"], "tolerance");
    if (!t.ok()) return t.status();
    req.set_tolerance(*t);  // the server checks its range and names the field
  }
  if (body.contains("route") && !body["route"].is_string())
    return invalidArgument("route: expected a string, one of service, policy (got " + std::string(body["route"].type_name()) + ")");
  const std::string route = body.value("route", std::string("service"));
  if (route == "policy") {
    req.set_use_policy(true);
    req.set_policy_first(true);
    req.set_refine(false);
  } else if (route != "service") {
    return invalidArgument("route: '" + route + "' is not one of service, policy");
  }
  req.set_return_trajectory(true);
  return req;
}

Status checkRouteServed(const std::string& route, const std::string& hand, const v1::GetModelInfoResponse& info) {
  if (route != "policy") return Status();
  std::string with_policy;
  for (const auto& e : info.end_effectors()) {
    if (e.name() == hand && e.has_policy()) return Status();
    if (e.has_policy()) with_policy += (with_policy.empty() ? "" : ", ") + e.name();
  }
  return invalidArgument("route: 'policy' runs the served policy alone, but the IK server serves no policy for the " + hand + " hand (" +
                         (with_policy.empty() ? std::string("it serves none: started with --policy none")
                                              : "its policy drives the " + with_policy + " hand") +
                         "); route 'service' answers by refinement");
}

Result<uint64_t> seedFromQuery(const std::string& text) {
  // Digits only: strtoull would take "-1" as 2^64 - 1 and " 1" or "+1" as 1.
  const std::string range = "an integer in [0, 18446744073709551615]";
  if (text.empty() || text.size() > 20 || !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return invalidArgument("seed: '" + text + "' is not " + range);
  uint64_t seed = 0;
  for (char c : text) {
    const uint64_t digit = static_cast<uint64_t>(c - '0');
    if (seed > (UINT64_MAX - digit) / 10) return invalidArgument("seed: '" + text + "' is not " + range);
    seed = seed * 10 + digit;
  }
  return seed;
}

namespace {

// The per-step records of a trajectory: joints by name, the hand and ZMP as given, the margin
// and clearance recomputed from the model.
json stepsJson(const RobotModel& model, const std::vector<Eigen::VectorXd>& q_act, const std::vector<Eigen::Vector3d>& hand_W,
               const std::vector<Eigen::Vector2d>& zmp_W) {
  KinematicsData data(model);
  forwardKinematics(model, data, model.q_nominal);
  const SupportPolygon polygon = SupportPolygon::fromFeet(model, data);
  json steps = json::array();
  for (size_t s = 0; s < q_act.size(); ++s) {
    const Eigen::VectorXd q_full = model.fullConfiguration(q_act[s]);
    forwardKinematics(model, data, q_full);
    steps.push_back({{"q", jointValues(model, q_full)},
                     {"hand_W", vec(hand_W[s])},
                     {"zmp_W", {zmp_W[s].x(), zmp_W[s].y()}},
                     {"com_W", vec(data.com_W)},
                     {"margin", polygon.signedDistance(zmp_W[s])},
                     {"clearance", minCollisionDistance(model, data, model.collision_pairs).distance}});
  }
  return steps;
}

}  // namespace

Result<json> answerJson(const RobotModel& model, const v1::SolveResponse& answer) {
  const int n = answer.trajectory_size();
  if (answer.hand_path_size() != n || answer.zmp_path_size() != n)
    return invalidArgument("answer: trajectory has " + std::to_string(n) + " entries but hand_path " +
                           std::to_string(answer.hand_path_size()) + " and zmp_path " + std::to_string(answer.zmp_path_size()));
  if (answer.q_final_size() != model.numActuated())
    return invalidArgument("answer: q_final has " + std::to_string(answer.q_final_size()) + " values, robot '" + model.name +
                           "' has " + std::to_string(model.numActuated()) + " actuated joints (does the server serve this robot?)");
  std::vector<Eigen::VectorXd> q_act;
  std::vector<Eigen::Vector3d> hand_W;
  std::vector<Eigen::Vector2d> zmp_W;
  for (int s = 0; s < n; ++s) {
    const auto& entry = answer.trajectory(s);
    if (entry.positions_size() != model.numActuated())
      return invalidArgument("answer: trajectory[" + std::to_string(s) + "] has " + std::to_string(entry.positions_size()) +
                             " values, expected " + std::to_string(model.numActuated()));
    q_act.emplace_back(Eigen::Map<const Eigen::VectorXd>(entry.positions().data(), model.numActuated()));
    hand_W.emplace_back(answer.hand_path(s).x(), answer.hand_path(s).y(), answer.hand_path(s).z());
    zmp_W.emplace_back(answer.zmp_path(s).x(), answer.zmp_path(s).y());
  }
  const json steps = stepsJson(model, q_act, hand_W, zmp_W);
  json out;
  switch (answer.status()) {
    case v1::REACHED: out["status"] = "REACHED"; break;
    case v1::NOT_REACHED: out["status"] = "NOT_REACHED"; break;
    default: out["status"] = "UNSPECIFIED"; break;
  }
  out["message"] = answer.message();
  out["final_error"] = answer.final_error();
  out["hand_final"] = {answer.hand_final().x(), answer.hand_final().y(), answer.hand_final().z()};
  json q_final = json::array();
  for (double v : answer.q_final()) q_final.push_back(v);
  out["q_final"] = q_final;
  out["min_stability_margin"] = answer.min_stability_margin();
  out["min_collision_distance"] = answer.min_collision_distance();
  out["policy_steps"] = answer.policy_steps();
  out["refine_steps"] = answer.refine_steps();
  out["policy_version"] = answer.policy_version();
  out["solve_time_ms"] = answer.solve_time_ms();
  out["steps"] = steps;
  return out;
}

Result<json> episodeJson(const RobotModel& model, const EpisodeRecord& episode) {
  const size_t n = episode.q.size();
  if (n == 0 || episode.hand_W.size() != n || episode.zmp_W.size() != n || episode.safe.size() != n)
    return invalidArgument("episode: " + std::to_string(n) + " configurations but " + std::to_string(episode.hand_W.size()) +
                           " hand positions, " + std::to_string(episode.zmp_W.size()) + " ZMPs and " + std::to_string(episode.safe.size()) +
                           " safety flags");
  for (const Eigen::VectorXd& q : episode.q)
    if (q.size() != model.numActuated())
      return invalidArgument("episode: a configuration has " + std::to_string(q.size()) + " values, robot '" + model.name + "' has " +
                             std::to_string(model.numActuated()) + " actuated joints");
  json steps = stepsJson(model, episode.q, episode.hand_W, episode.zmp_W);
  double min_margin = 1e9, min_clearance = 1e9;
  for (size_t s = 0; s < n; ++s) {
    steps[s]["safe"] = static_cast<bool>(episode.safe[s]);
    min_margin = std::min(min_margin, steps[s]["margin"].get<double>());
    min_clearance = std::min(min_clearance, steps[s]["clearance"].get<double>());
  }
  json out;
  out["status"] = episode.reached ? "REACHED" : "NOT_REACHED";
  out["message"] = episode.first_unsafe_step < 0 ? "" : "first unsafe step: " + std::to_string(episode.first_unsafe_step);
  out["final_error"] = episode.final_error;
  out["hand_final"] = vec(episode.hand_W.back());
  json q_final = json::array();
  for (int a = 0; a < episode.q.back().size(); ++a) q_final.push_back(episode.q.back()[a]);
  out["q_final"] = q_final;
  out["min_stability_margin"] = min_margin;
  out["min_collision_distance"] = min_clearance;
  out["policy_steps"] = static_cast<int>(n) - 1;
  out["refine_steps"] = 0;
  out["steps"] = steps;
  return out;
}

}  // namespace poise::view
