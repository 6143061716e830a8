// `poise robot` (robot summary at a configuration), `poise robot check` (common/robot_check.h),
// `poise robot frames` (every link's pose) and `poise episode` (one random-policy episode).
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <string>
#include <nlohmann/json.hpp>

#include "common/environment.h"
#include "common/kinematics.h"
#include "common/atomic_file.h"
#include "common/robot_check.h"
#include "common/robot_init.h"
#include "common/self_collision.h"
#include "common/support_polygon.h"
#include "common/zmp.h"
#include "common/cli_flags.h"

namespace poise::cli {
namespace {

using nlohmann::json;

json vec(const Eigen::VectorXd& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

// Applies --q NAME=RAD assignments to the nominal configuration.
Result<Eigen::VectorXd> configurationFromFlags(const RobotModel& model, const std::vector<std::string>& assignments) {
  Eigen::VectorXd q = model.q_nominal;
  for (const std::string& a : assignments) {
    const size_t eq = a.find('=');
    if (eq == std::string::npos) return invalidArgument("--q '" + a + "': expected NAME=RAD");
    const std::string name = a.substr(0, eq);
    const int j = model.findJoint(name);
    if (j < 0) return invalidArgument("--q " + name + ": no movable joint of that name in " + model.name);
    auto v = parseFinite("--q " + name, a.substr(eq + 1));
    if (!v.ok()) return v.status();
    if (*v < model.joints[j].lower || *v > model.joints[j].upper)
      return invalidArgument("--q " + name + ": " + a.substr(eq + 1) + " outside the joint limits [" +
                             std::to_string(model.joints[j].lower) + ", " + std::to_string(model.joints[j].upper) + "]");
    q[j] = *v;
  }
  return q;
}

// --robot (the default robot without it). `inspecting`: load past pairs that always overlap, so
// frames and check can show a config the loader would refuse.
Result<RobotModelPtr> robotFromFlags(const Flags& flags, bool inspecting = false) {
  RobotLoadOptions load;
  load.allow_static_overlaps = inspecting;
  return loadRobotModel(flags.get("--robot", defaultRobotConfigPath()), load);
}

json pose(const Pose& X) {
  json R = json::array();
  for (int r = 0; r < 3; ++r) R.push_back({X.R(r, 0), X.R(r, 1), X.R(r, 2)});
  return {{"p", vec(X.p)}, {"R", R}};
}

std::string axisName(const Eigen::Vector3d& a_W) {
  // The W axis a link axis points along, when it does (within 1 deg): what a config's
  // `forward` / `up` / `tip` fields are read against.
  static const char* kNames[] = {"+x", "-x", "+y", "-y", "+z", "-z"};
  for (int k = 0; k < 6; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[k / 2] = k % 2 ? -1.0 : 1.0;
    if (a_W.dot(e) > std::cos(M_PI / 180.0)) return std::string("W") + kNames[k];
  }
  char b[64];
  std::snprintf(b, sizeof b, "[%.2f %.2f %.2f]", a_W.x(), a_W.y(), a_W.z());
  return b;
}

// `poise robot frames`: every link frame in W and in its parent, at the nominal pose (or --q).
int framesCommand(int argc, char** argv) {
  Flags flags({"--robot"}, {"--q"}, {"--json"});
  if (Status st = flags.parse(argc, argv, 3); !st.ok()) return fail("robot frames", st);
  auto model = robotFromFlags(flags, /*inspecting=*/true);
  if (!model.ok()) return fail("robot frames", model.status());
  const RobotModel& m = **model;
  auto q = configurationFromFlags(m, flags.all("--q"));
  if (!q.ok()) return fail("robot frames", q.status());
  KinematicsData data(m);
  forwardKinematics(m, data, *q);
  json links = json::array();
  for (size_t l = 0; l < m.links.size(); ++l) {
    const Link& link = m.links[l];
    const Pose X_parent_link = link.parent >= 0 ? data.X_W_link[link.parent].inverse() * data.X_W_link[l] : data.X_W_link[l];
    links.push_back({{"link", link.name},
                     {"parent", link.parent >= 0 ? m.links[link.parent].name : ""},
                     {"joint", link.joint_name},
                     {"mass", link.mass},
                     {"X_W", pose(data.X_W_link[l])},
                     {"X_parent", pose(X_parent_link)}});
  }
  if (flags.has("--json")) {
    std::printf("%s\n", json{{"robot", m.name}, {"frame", "W: base sole centre, x forward, z up"}, {"links", links}}.dump().c_str());
    return kExitOk;
  }
  std::printf("%s: link frames in W (base sole centre, x forward, z up), m; axes: where the link's x / y / z point in W\n", m.name.c_str());
  std::printf("%-24s %-24s %-28s %-10s %-10s %-10s\n", "link", "parent", "p_W", "x", "y", "z");
  for (size_t l = 0; l < m.links.size(); ++l) {
    const Pose& X = data.X_W_link[l];
    char p[64];
    std::snprintf(p, sizeof p, "[%.4f %.4f %.4f]", X.p.x(), X.p.y(), X.p.z());
    std::printf("%-24s %-24s %-28s %-10s %-10s %-10s\n", m.links[l].name.c_str(),
                m.links[l].parent >= 0 ? m.links[m.links[l].parent].name.c_str() : "-", p, axisName(X.R.col(0)).c_str(),
                axisName(X.R.col(1)).c_str(), axisName(X.R.col(2)).c_str());
  }
  return kExitOk;
}

// `poise robot check`: every problem at once (common/robot_check.h); exit 0 only when clean.
int checkCommand(int argc, char** argv) {
  Flags flags({"--robot", "--samples", "--seed"}, {}, {"--json"});
  if (Status st = flags.parse(argc, argv, 3); !st.ok()) return fail("robot check", st);
  RobotCheckOptions options;
  auto samples = flags.getIntInRange("--samples", 1, 1000000, options.samples);
  if (!samples.ok()) return fail("robot check", samples.status());
  auto seed = flags.getIntInRange("--seed", 0, 1 << 30, static_cast<int>(options.seed));
  if (!seed.ok()) return fail("robot check", seed.status());
  options.samples = *samples;
  options.seed = static_cast<uint64_t>(*seed);
  auto model = robotFromFlags(flags, /*inspecting=*/true);  // the always-overlapping pairs are reported below
  if (!model.ok()) return fail("robot check", model.status());
  const std::vector<RobotProblem> problems = checkRobot(**model, options);
  if (flags.has("--json")) {
    json list = json::array();
    for (const RobotProblem& p : problems)
      list.push_back({{"check", p.check}, {"field", p.field}, {"message", p.message}, {"suggestion", p.suggestion}});
    std::printf("%s\n", json{{"robot", (*model)->name},
                             {"config", (*model)->config_path},
                             {"samples", options.samples},
                             {"clean", problems.empty()},
                             {"problems", list}}
                            .dump()
                            .c_str());
  } else if (problems.empty()) {
    std::printf("%s: clean (%d actuated joints, %zu collision pairs over %d sampled configurations)\n", (*model)->name.c_str(),
                (*model)->numActuated(), (*model)->collision_pairs.size(), options.samples);
  } else {
    std::printf("%s: %zu problem%s\n", (*model)->name.c_str(), problems.size(), problems.size() == 1 ? "" : "s");
    for (const RobotProblem& p : problems)
      std::printf("- [%s] %s: %s\n  suggestion: %s\n", p.check.c_str(), p.field.c_str(), p.message.c_str(), p.suggestion.c_str());
  }
  return problems.empty() ? kExitOk : kExitBadInput;
}

// `poise robot init`: a draft config from a URDF (common/robot_init.h), then the check's report on it.
int initCommand(int argc, char** argv) {
  Flags flags({"--urdf", "--out", "--name"}, {}, {});
  if (Status st = flags.parse(argc, argv, 3); !st.ok()) return fail("robot init", st);
  if (!flags.has("--urdf")) return fail("robot init", invalidArgument("--urdf: required (the robot's URDF file)"));
  if (!flags.has("--out")) return fail("robot init", invalidArgument("--out: required (the config file to write)"));
  namespace fs = std::filesystem;
  const fs::path out = flags.get("--out"), urdf = fs::absolute(flags.get("--urdf"));
  if (fs::exists(out)) return fail("robot init", invalidArgument("--out " + out.string() + ": exists; remove it or name another file"));
  RobotInitOptions options;
  options.urdf_path = urdf.string();
  std::error_code ec;
  const fs::path rel = fs::relative(urdf, fs::absolute(out).parent_path(), ec);
  options.urdf_in_config = ec || rel.empty() ? urdf.string() : rel.string();
  options.name = flags.get("--name");
  auto draft = draftRobotConfig(options);
  if (!draft.ok()) return fail("robot init", draft.status());
  if (Status st = writeFileAtomically(out.string(), *draft); !st.ok()) return fail("robot init", st.withContext("--out"));
  std::printf("wrote %s; what `poise robot check` says of it:\n", out.string().c_str());
  RobotLoadOptions load;
  load.allow_static_overlaps = true;
  auto model = loadRobotModel(out.string(), load);
  if (!model.ok()) {
    std::printf("- it does not load yet: %s\n", model.status().message().c_str());
    return kExitOk;
  }
  auto problems = checkRobot(**model);
  // The pairs that overlap everywhere go into ignore_pairs at once (what check would ask for).
  std::string always;
  for (const RobotProblem& p : problems)
    if (p.check == "collision.always") {
      const size_t a = p.message.find("'"), b = p.message.find("'", a + 1), c = p.message.find("'", b + 1), d = p.message.find("'", c + 1);
      always += "    - [" + p.message.substr(a + 1, b - a - 1) + ", " + p.message.substr(c + 1, d - c - 1) + "]   # overlap in every sampled configuration\n";
    }
  if (!always.empty()) {
    std::string text = *draft;
    const std::string key = "  ignore_pairs:";
    size_t at = text.find('\n', text.find(key)) + 1;
    if (text.compare(at, 7, "    []\n") == 0) text.erase(at, 7);
    text.insert(at, always);
    if (Status st = writeFileAtomically(out.string(), text); !st.ok()) return fail("robot init", st.withContext("--out"));
    auto again = loadRobotModel(out.string(), load);
    if (!again.ok()) return fail("robot init", again.status());
    problems = checkRobot(**again);
  }
  if (problems.empty()) std::printf("- clean (still read every guess in it)\n");
  for (const RobotProblem& p : problems) std::printf("- [%s] %s: %s\n  suggestion: %s\n", p.check.c_str(), p.field.c_str(), p.message.c_str(), p.suggestion.c_str());
  return kExitOk;
}

}  // namespace

int robotCommand(int argc, char** argv) {
  if (argc > 2 && std::string(argv[2]) == "init") return initCommand(argc, argv);
  if (argc > 2 && std::string(argv[2]) == "check") return checkCommand(argc, argv);
  if (argc > 2 && std::string(argv[2]) == "frames") return framesCommand(argc, argv);
  Flags flags({"--robot"}, {"--q"}, {"--json"});
  if (Status st = flags.parse(argc, argv, 2); !st.ok()) return fail("robot", st);
  auto model = robotFromFlags(flags);
  if (!model.ok()) return fail("robot", model.status());
  const RobotModel& m = **model;
  auto q = configurationFromFlags(m, flags.all("--q"));
  if (!q.ok()) return fail("robot", q.status());

  KinematicsData data(m);
  forwardKinematics(m, data, *q);
  const SupportPolygon polygon = SupportPolygon::fromFeet(m, data);
  const Eigen::Vector2d zmp_W = staticZmp(data);
  const double margin = polygon.signedDistance(zmp_W);
  const CollisionDistance coll = minCollisionDistance(m, data, m.collision_pairs);

  json out;
  out["robot"] = m.name;
  out["config"] = m.config_path;
  out["fingerprint"] = fingerprintHex(m.fingerprint);
  out["dof_total"] = m.dof();
  json names = json::array();
  for (int q_index : m.actuated) names.push_back(m.joints[q_index].name);
  out["actuated_joints"] = names;
  out["mass"] = m.total_mass;
  out["height"] = robotHeight(m, data);
  out["com"] = vec(data.com_W);
  json ees = json::object();
  for (int e = 0; e < static_cast<int>(m.end_effectors.size()); ++e) ees[m.end_effectors[e].name] = vec(endEffectorPosition(m, data, e));
  out["end_effectors"] = ees;
  out["zmp"] = vec(zmp_W);
  json poly = json::array();
  for (const auto& v : polygon.vertices()) poly.push_back(vec(v));
  out["support_polygon"] = poly;
  out["stability_margin"] = margin;
  out["stable"] = margin >= 0.0;
  out["min_collision_distance"] = coll.distance;
  if (coll.capsule_a >= 0)
    out["closest_links"] = {m.links[m.capsules[coll.capsule_a].link].name, m.links[m.capsules[coll.capsule_b].link].name};
  out["collision_free"] = coll.distance > 0.0;

  if (flags.has("--json")) {
    std::printf("%s\n", out.dump().c_str());
  } else {
    std::printf("%s: %d DoF, %d actuated, mass %.4f kg, height %.3f m\n", m.name.c_str(), m.dof(), m.numActuated(), m.total_mass,
                out["height"].get<double>());
    std::printf("CoM (W) [%.4f %.4f %.4f]  static ZMP [%.4f %.4f]  margin %.4f m (%s)\n", data.com_W.x(), data.com_W.y(),
                data.com_W.z(), zmp_W.x(), zmp_W.y(), margin, margin >= 0 ? "stable" : "UNSTABLE");
    for (int e = 0; e < static_cast<int>(m.end_effectors.size()); ++e) {
      const Eigen::Vector3d p = endEffectorPosition(m, data, e);
      std::printf("hand %-6s [%.4f %.4f %.4f]\n", m.end_effectors[e].name.c_str(), p.x(), p.y(), p.z());
    }
    std::printf("min collision distance %.4f m over %zu pairs\n", coll.distance, m.collision_pairs.size());
  }
  return kExitOk;
}

int episodeCommand(int argc, char** argv) {
  Flags flags({"--robot", "--seed", "--hand"}, {}, {"--json"});
  if (Status st = flags.parse(argc, argv, 2); !st.ok()) return fail("episode", st);
  auto model = robotFromFlags(flags);
  if (!model.ok()) return fail("episode", model.status());
  auto seed = flags.getInt("--seed", 1);
  if (!seed.ok()) return fail("episode", seed.status());
  EnvConfig cfg;
  cfg.seed = static_cast<uint64_t>(*seed);
  cfg.hand = flags.get("--hand", cfg.hand);
  auto env = ReachEnv::create(*model, cfg);
  if (!env.ok()) return fail("episode", env.status());
  if (Status st = env->reset(); !st.ok()) return fail("episode", st);

  const double start_distance = (env->handPosition() - env->goal()).norm();
  Eigen::VectorXd action(env->actionSize());
  double total_reward = 0.0, min_margin = 1e9;
  int unstable = 0, colliding = 0;
  StepResult r;
  while (true) {
    for (int a = 0; a < action.size(); ++a) action[a] = env->rng().uniform(-env->actionBound(), env->actionBound());
    r = env->step(action);
    total_reward += r.reward;
    min_margin = std::min(min_margin, r.margin);
    unstable += !r.stable;
    colliding += !r.collision_free;
    if (r.done || r.truncated) break;
  }
  json out = {{"steps", env->steps()},         {"return", total_reward},     {"start_distance", start_distance},
              {"final_distance", r.distance},  {"reached", r.done},          {"unstable_steps", unstable},
              {"colliding_steps", colliding},  {"min_stability_margin", min_margin}, {"goal", vec(env->goal())}};
  if (flags.has("--json"))
    std::printf("%s\n", out.dump().c_str());
  else
    std::printf("random-policy episode: %d steps, return %.2f, hand-goal distance %.3f -> %.3f m, %d unstable and %d colliding steps, min ZMP margin %.4f m\n",
                env->steps(), total_reward, start_distance, r.distance, unstable, colliding, min_margin);
  return kExitOk;
}

}  // namespace poise::cli
