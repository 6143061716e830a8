// `poise ik`: one IK query to a running poise-ik-server (deploy/ik_client.h).
//   poise ik --server HOST:PORT --hand right --goal X Y Z [--start NAME=RAD ...] [--tolerance M]
//            [--token T] [--tls-ca FILE] [--tls-server-name NAME] [--trajectory] [--no-refine]
//            [--json] [--timeout-ms N]
// Exit codes: 0 answered (REACHED or NOT_REACHED, see the output), 2 bad input (a flag, or the
// server's INVALID_ARGUMENT naming the field), 1 any other gRPC error (the status code is printed).
// --timeout-ms is the solve's deadline (the model-info call that names the joints, and connects,
// gets 10 s of its own); when it cuts the solve short and the server sent its best safe answer
// so far (proto/ik_service.proto), that answer is printed ("deadline_exceeded": true in --json)
// and the exit code is 1.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/cli_flags.h"
#include "deploy/ik_client.h"

namespace poise::cli {
namespace {

namespace v1 = poise::ik::v1;
using json = nlohmann::json;

int grpcFail(const grpc::Status& st) {
  std::fprintf(stderr, "poise ik: error: %s: %s\n", ikrpc::grpcCodeName(st.error_code()), st.error_message().c_str());
  return st.error_code() == grpc::StatusCode::INVALID_ARGUMENT ? kExitBadInput : kExitFailure;
}

const char* statusName(v1::SolveStatus s) {
  switch (s) {
    case v1::REACHED: return "REACHED";
    case v1::NOT_REACHED: return "NOT_REACHED";
    case v1::INVALID: return "INVALID";
    default: return "UNSPECIFIED";
  }
}

}  // namespace

int ikCommand(int argc, char** argv) {
  std::vector<char*> rest;
  auto goal = takeTripleFlag(argc, argv, 2, "--goal", &rest);
  if (!goal.ok()) return fail("ik", goal.status());
  Flags flags({"--server", "--hand", "--tolerance", "--token", "--tls-ca", "--tls-server-name", "--timeout-ms"}, {"--start"},
              {"--json", "--trajectory", "--no-refine"});
  if (Status st = flags.parse(static_cast<int>(rest.size()), rest.data(), 2); !st.ok()) return fail("ik", st);
  if (!flags.positional().empty()) return fail("ik", invalidArgument("unexpected argument '" + flags.positional()[0] + "'"));
  if (!flags.has("--server")) return fail("ik", invalidArgument("--server: missing HOST:PORT"));
  if (!flags.has("--hand")) return fail("ik", invalidArgument("--hand: missing (e.g. right)"));
  if (!goal->given) return fail("ik", invalidArgument("--goal: missing X Y Z (m, frame W)"));

  v1::SolveRequest req;
  req.set_hand(flags.get("--hand"));
  req.mutable_goal()->set_x(goal->v[0]);
  req.mutable_goal()->set_y(goal->v[1]);
  req.mutable_goal()->set_z(goal->v[2]);
  for (const std::string& s : flags.all("--start")) {
    const size_t eq = s.find('=');
    if (eq == std::string::npos || eq == 0) return fail("ik", invalidArgument("--start: expected NAME=RAD, got '" + s + "'"));
    auto v = parseFinite("--start " + s.substr(0, eq), s.substr(eq + 1));
    if (!v.ok()) return fail("ik", v.status());
    v1::JointValue* j = req.mutable_start()->add_joints();
    j->set_name(s.substr(0, eq));
    j->set_position(*v);
  }
  if (flags.has("--tolerance")) {
    auto t = flags.getDouble("--tolerance", 0.001);
    if (!t.ok()) return fail("ik", t.status());
    req.set_tolerance(*t);
  }
  if (flags.has("--no-refine")) req.set_refine(false);
  req.set_return_trajectory(flags.has("--trajectory"));
  auto timeout_ms = flags.getInt("--timeout-ms", 5000);
  if (!timeout_ms.ok()) return fail("ik", timeout_ms.status());
  if (*timeout_ms < 1) return fail("ik", invalidArgument("--timeout-ms: must be >= 1"));
  const std::chrono::milliseconds timeout(*timeout_ms);

  const ikrpc::IkClientOptions opt = ikrpc::clientOptionsFromFlags(flags);
  auto client = ikrpc::IkClient::connect(opt);
  if (!client.ok()) return fail("ik", client.status());

  v1::GetModelInfoResponse info;  // joint names for the output
  if (grpc::Status st = (*client)->modelInfo(&info, std::max(timeout, std::chrono::milliseconds(10000))); !st.ok()) return grpcFail(st);
  v1::SolveResponse resp;
  const auto t0 = std::chrono::steady_clock::now();
  bool cut = false;
  if (grpc::Status st = (*client)->solve(req, &resp, timeout); !st.ok()) {
    if (st.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED || resp.status() == v1::SOLVE_STATUS_UNSPECIFIED) return grpcFail(st);
    cut = true;
    std::fprintf(stderr, "poise ik: DEADLINE_EXCEEDED after %lld ms: the best safe answer so far follows\n",
                 static_cast<long long>(timeout.count()));
  }
  const double round_trip_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

  auto jointName = [&](int a) { return a < info.actuated_joints_size() ? info.actuated_joints(a).name() : "q" + std::to_string(a); };
  if (flags.has("--json")) {
    json out;
    out["status"] = statusName(resp.status());
    out["message"] = resp.message();
    out["final_error"] = resp.final_error();
    json q = json::object();
    for (int a = 0; a < resp.q_final_size(); ++a) q[jointName(a)] = resp.q_final(a);
    out["q_final"] = q;
    out["hand_final"] = {resp.hand_final().x(), resp.hand_final().y(), resp.hand_final().z()};
    out["steps"] = resp.steps();
    out["policy_steps"] = resp.policy_steps();
    out["refine_steps"] = resp.refine_steps();
    out["min_stability_margin"] = resp.min_stability_margin();
    out["min_collision_distance"] = resp.min_collision_distance();
    out["policy_version"] = resp.policy_version();
    out["solve_time_ms"] = resp.solve_time_ms();
    out["round_trip_ms"] = round_trip_ms;
    out["deadline_exceeded"] = cut;
    if (flags.has("--trajectory")) {
      json traj = json::array(), hand = json::array(), zmp = json::array();
      for (const auto& t : resp.trajectory()) traj.push_back(std::vector<double>(t.positions().begin(), t.positions().end()));
      for (const auto& h : resp.hand_path()) hand.push_back({h.x(), h.y(), h.z()});
      for (const auto& z : resp.zmp_path()) zmp.push_back({z.x(), z.y()});
      out["trajectory"] = traj;
      out["hand_path"] = hand;
      out["zmp_path"] = zmp;
    }
    std::printf("%s\n", out.dump(2).c_str());
    return cut ? kExitFailure : kExitOk;
  }
  std::printf("%s  error %.3f mm  steps %d (policy %d, refine %d)  min ZMP margin %.1f mm  min clearance %.1f mm\n",
              statusName(resp.status()), resp.final_error() * 1000.0, resp.steps(), resp.policy_steps(), resp.refine_steps(),
              resp.min_stability_margin() * 1000.0, resp.min_collision_distance() * 1000.0);
  std::printf("hand_final %.4f %.4f %.4f m (W)  policy v%llu  solve %.2f ms, round trip %.2f ms\n", resp.hand_final().x(),
              resp.hand_final().y(), resp.hand_final().z(), static_cast<unsigned long long>(resp.policy_version()), resp.solve_time_ms(),
              round_trip_ms);
  std::string q;
  for (int a = 0; a < resp.q_final_size(); ++a) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), "%s%s=%.4f", a ? " " : "", jointName(a).c_str(), resp.q_final(a));
    q += buf;
  }
  std::printf("q_final %s\n", q.c_str());
  if (!resp.message().empty()) std::printf("%s\n", resp.message().c_str());
  return cut ? kExitFailure : kExitOk;
}

}  // namespace poise::cli
