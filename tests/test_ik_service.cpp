// The gRPC IK service against a real poise-ik-server process (started from POISE_BIN_DIR on an
// ephemeral port, stopped with SIGTERM; it must exit 0 by itself): random reachable goals solved
// with the shipped policy and every returned trajectory replayed through a fresh environment
// (stable, collision-free, within the limits and the per-step bound); SolveBatch agrees with
// Solve; GetModelInfo; every bad-input class answered INVALID_ARGUMENT naming the field; a seeded
// stream of malformed requests after which the server still answers; deadlines; bearer token;
// TLS; health; reflection; hot reload from the policy file and from the DDS weights topic; the
// `poise ik` CLI and the Python example client.
#include <google/protobuf/descriptor.pb.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "actor/policy.h"
#include "actor/policy_wire.h"
#include "common/atomic_file.h"
#include "common/environment.h"
#include "deploy/ik_client.h"
#include "deploy/ik_server_child.h"
#include "proto/dds_transport.h"
#include "proto/wire_convert.h"
#include "test_support.h"
#include "tests/grpc_std/health_client.grpc.pb.h"
#include "tests/grpc_std/reflection_client.grpc.pb.h"

namespace poise {
namespace {

namespace fs = std::filesystem;
namespace v1 = poise::ik::v1;
using ikrpc::IkClient;
using ikrpc::IkServerChild;
using std::chrono::milliseconds;

const std::string kServerExe = std::string(POISE_BIN_DIR) + "/poise-ik-server";
const std::string kPolicyPath = std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin";

std::string tempDir() {
  static const std::string dir = [] {
    const fs::path d = fs::temp_directory_path() / ("poise_ik_service_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d.string();
  }();
  return dir;
}

std::unique_ptr<IkServerChild> startServer(const std::vector<std::string>& extra, const std::string& name) {
  std::vector<std::string> args = {"--port", "0"};
  args.insert(args.end(), extra.begin(), extra.end());
  auto c = IkServerChild::start(kServerExe, args, tempDir() + "/" + name + ".log");
  EXPECT_TRUE(c.ok()) << c.status().message();
  return c.ok() ? std::move(c).value() : nullptr;
}

std::unique_ptr<IkClient> clientFor(const std::string& target, const std::string& token = "", const std::string& ca = "") {
  ikrpc::IkClientOptions o;
  o.target = target;
  o.token = token;
  o.tls_ca_file = ca;
  auto c = IkClient::connect(o);
  EXPECT_TRUE(c.ok()) << c.status().message();
  return std::move(c).value();
}

v1::SolveRequest requestFor(const Eigen::VectorXd& q0, const Eigen::Vector3d& goal, bool trajectory = true) {
  v1::SolveRequest r;
  r.set_hand("right");
  for (int a = 0; a < q0.size(); ++a) r.mutable_start()->add_positions(q0[a]);
  r.mutable_goal()->set_x(goal.x());
  r.mutable_goal()->set_y(goal.y());
  r.mutable_goal()->set_z(goal.z());
  r.set_tolerance(0.001);
  r.set_return_trajectory(trajectory);
  return r;
}

struct Goal {
  Eigen::VectorXd q0;
  Eigen::Vector3d goal;
};

std::vector<Goal> randomGoals(uint64_t seed, int n) {
  EnvConfig c;
  c.seed = seed;
  ReachEnv env(test::defaultRobot(), c);
  std::vector<Goal> out;
  for (int i = 0; i < n; ++i) {
    EXPECT_TRUE(env.reset().ok());
    out.push_back({env.q(), env.goal()});
  }
  return out;
}

Eigen::VectorXd vec(const google::protobuf::RepeatedField<double>& r) {
  Eigen::VectorXd v(r.size());
  for (int i = 0; i < r.size(); ++i) v[i] = r[i];
  return v;
}

// Replays a returned trajectory through a fresh environment: every step within the per-step bound
// and the limits, stable and collision-free; it ends at q_final with the reported error.
void expectTrajectorySafe(const Goal& g, const v1::SolveResponse& r) {
  const RobotModel& m = *test::defaultRobot();
  EnvConfig cfg;
  cfg.max_steps = 100000;
  ReachEnv env(test::defaultRobot(), cfg);
  ASSERT_TRUE(env.resetTo(g.q0, g.goal).ok());
  ASSERT_GT(r.trajectory_size(), 0);
  ASSERT_EQ(r.hand_path_size(), r.trajectory_size());
  ASSERT_EQ(r.zmp_path_size(), r.trajectory_size());
  EXPECT_TRUE(vec(r.trajectory(0).positions()).isApprox(g.q0, 1e-12));
  const Eigen::VectorXd lo = m.actuatedLower(), hi = m.actuatedUpper();
  for (int k = 1; k < r.trajectory_size(); ++k) {
    const Eigen::VectorXd qk = vec(r.trajectory(k).positions()), qp = vec(r.trajectory(k - 1).positions());
    ASSERT_EQ(qk.size(), m.numActuated());
    const Eigen::VectorXd step = qk - qp;
    EXPECT_LE(step.cwiseAbs().maxCoeff(), env.actionBound() + 1e-12) << "step " << k;
    const StepResult s = env.step(step);
    EXPECT_TRUE(s.stable) << "step " << k << " margin " << s.margin;
    EXPECT_TRUE(s.collision_free) << "step " << k;
    EXPECT_TRUE((qk.array() >= lo.array() - 1e-12).all() && (qk.array() <= hi.array() + 1e-12).all()) << "step " << k;
    const Eigen::Vector3d h(r.hand_path(k).x(), r.hand_path(k).y(), r.hand_path(k).z());
    EXPECT_LT((h - env.handPosition()).norm(), 1e-9) << "hand_path " << k;
  }
  EXPECT_TRUE(env.q().isApprox(vec(r.q_final()), 1e-12));
  EXPECT_NEAR((env.handPosition() - g.goal).norm(), r.final_error(), 1e-9);
  const StepResult stop = env.step(Eigen::VectorXd::Zero(env.actionSize()));
  if (r.status() == v1::REACHED) {
    EXPECT_LE(r.final_error(), 0.001);
    EXPECT_TRUE(stop.stable && stop.collision_free);
  }
  EXPECT_EQ(r.steps(), r.policy_steps() + r.refine_steps());
}

// One plain server for most tests.
class IkService : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    server_ = startServer({}, "plain").release();
    if (server_) client_ = clientFor(server_->address()).release();
  }
  static void TearDownTestSuite() {
    delete client_;
    client_ = nullptr;
    if (server_) {
      EXPECT_EQ(server_->stop(milliseconds(10000)), 0) << server_->log();
      delete server_;
      server_ = nullptr;
    }
  }
  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    ASSERT_TRUE(server_->running()) << server_->log();
  }
  // The call must fail with INVALID_ARGUMENT whose message contains `field`.
  static void expectInvalid(const v1::SolveRequest& r, const std::string& field) {
    v1::SolveResponse resp;
    const grpc::Status st = client_->solve(r, &resp, milliseconds(10000));
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field << ": " << st.error_message();
    EXPECT_NE(st.error_message().find(field), std::string::npos) << "message '" << st.error_message() << "' does not name '" << field << "'";
  }
  static IkServerChild* server_;
  static IkClient* client_;
};
IkServerChild* IkService::server_ = nullptr;
IkClient* IkService::client_ = nullptr;

TEST_F(IkService, SolvesRandomReachableGoalsSafelyWithTheShippedPolicy) {
  const std::vector<Goal> goals = randomGoals(4711, 20);
  int reached = 0;
  for (size_t i = 0; i < goals.size(); ++i) {
    SCOPED_TRACE("goal " + std::to_string(i));
    v1::SolveResponse r;
    const grpc::Status st = client_->solve(requestFor(goals[i].q0, goals[i].goal), &r, milliseconds(20000));
    ASSERT_TRUE(st.ok()) << st.error_message();
    ASSERT_TRUE(r.status() == v1::REACHED || r.status() == v1::NOT_REACHED) << r.status();
    reached += r.status() == v1::REACHED;
    EXPECT_GT(r.policy_version(), 0u);
    EXPECT_GE(r.min_stability_margin(), 0.0);
    EXPECT_GT(r.min_collision_distance(), 0.0);
    EXPECT_GT(r.solve_time_ms(), 0.0);
    expectTrajectorySafe(goals[i], r);
  }
  // The floor catches a broken service; precision itself is the solver's test and the benchmark.
  std::printf("%d of %zu goals reached 1 mm\n", reached, goals.size());
  EXPECT_GE(reached, 14) << reached << " of 20 reached 1 mm";
}

TEST_F(IkService, NominalStartAndNamedJoints) {
  const RobotModel& m = *test::defaultRobot();
  v1::SolveRequest r;
  r.set_hand("right");
  r.mutable_goal()->set_x(0.15);
  r.mutable_goal()->set_y(-0.12);
  r.mutable_goal()->set_z(0.55);
  r.set_return_trajectory(true);
  v1::SolveResponse nominal;
  ASSERT_TRUE(client_->solve(r, &nominal, milliseconds(10000)).ok());
  EXPECT_TRUE(vec(nominal.trajectory(0).positions()).isApprox(m.actuatedConfiguration(m.q_nominal), 1e-12));
  // One joint by name; the rest keep the nominal pose.
  const int a = 5;
  const JointInfo& j = m.joints[m.actuated[a]];
  const double v = 0.5 * (j.lower + j.upper);
  v1::JointValue* jv = r.mutable_start()->add_joints();
  jv->set_name(j.name);
  jv->set_position(v);
  v1::SolveResponse named;
  ASSERT_TRUE(client_->solve(r, &named, milliseconds(10000)).ok());
  Eigen::VectorXd expect = m.actuatedConfiguration(m.q_nominal);
  expect[a] = v;
  EXPECT_TRUE(vec(named.trajectory(0).positions()).isApprox(expect, 1e-12));
  // return_trajectory false: no paths, same answer.
  r.set_return_trajectory(false);
  v1::SolveResponse small;
  ASSERT_TRUE(client_->solve(r, &small, milliseconds(10000)).ok());
  EXPECT_EQ(small.trajectory_size(), 0);
  EXPECT_EQ(small.hand_path_size(), 0);
  EXPECT_TRUE(vec(small.q_final()).isApprox(vec(named.q_final()), 1e-12));
}

// A query for which no route can run (refinement off, and no policy for that hand) is NOT_REACHED
// in 0 steps with the reason, not only the distance it stayed at.
TEST_F(IkService, QueryWithNoRouteToRunSaysWhy) {
  v1::SolveRequest r;
  r.set_hand("left");  // the shipped policy drives the right hand
  r.mutable_goal()->set_x(0.15);
  r.mutable_goal()->set_y(0.12);
  r.mutable_goal()->set_z(0.55);
  r.set_refine(false);
  v1::SolveResponse out;
  ASSERT_TRUE(client_->solve(r, &out, milliseconds(10000)).ok());
  EXPECT_EQ(out.status(), v1::NOT_REACHED);
  EXPECT_NE(out.message().find("nothing ran: refine is false and no policy is served for the left hand"), std::string::npos) << out.message();
  r.set_use_policy(false);
  r.set_hand("right");
  ASSERT_TRUE(client_->solve(r, &out, milliseconds(10000)).ok());
  EXPECT_NE(out.message().find("refine and use_policy are both false"), std::string::npos) << out.message();
}

TEST_F(IkService, SolveBatchAgreesWithSolve) {
  const std::vector<Goal> goals = randomGoals(99, 8);
  v1::SolveBatchRequest batch;
  for (const Goal& g : goals) *batch.add_queries() = requestFor(g.q0, g.goal, false);
  v1::SolveBatchResponse br;
  const grpc::Status st = client_->solveBatch(batch, &br, milliseconds(30000));
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_EQ(br.results_size(), 8);
  for (int i = 0; i < 8; ++i) {
    v1::SolveResponse one;
    ASSERT_TRUE(client_->solve(batch.queries(i), &one, milliseconds(10000)).ok());
    EXPECT_EQ(br.results(i).status(), one.status()) << i;
    EXPECT_TRUE(vec(br.results(i).q_final()).isApprox(vec(one.q_final()), 1e-12)) << i;
    EXPECT_DOUBLE_EQ(br.results(i).final_error(), one.final_error()) << i;
  }
  // continue_on_error: the bad query gets INVALID with the field named, the others are solved.
  batch.mutable_queries(3)->mutable_goal()->set_y(std::nan(""));
  batch.set_continue_on_error(true);
  v1::SolveBatchResponse partial;
  ASSERT_TRUE(client_->solveBatch(batch, &partial, milliseconds(30000)).ok());
  ASSERT_EQ(partial.results_size(), 8);
  EXPECT_EQ(partial.results(3).status(), v1::INVALID);
  EXPECT_NE(partial.results(3).message().find("queries[3].goal.y is NaN"), std::string::npos) << partial.results(3).message();
  EXPECT_EQ(partial.results(2).status(), br.results(2).status());
  // Without it the whole call fails, naming the query.
  batch.set_continue_on_error(false);
  v1::SolveBatchResponse none;
  const grpc::Status bad = client_->solveBatch(batch, &none, milliseconds(30000));
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(bad.error_message().find("queries[3].goal.y is NaN"), std::string::npos) << bad.error_message();
}

// Concurrent clients (one channel each) get the answers a single client gets, none rejected.
TEST_F(IkService, ConcurrentClientsGetTheSequentialAnswers) {
  const std::vector<Goal> goals = randomGoals(1234, 12);
  std::vector<v1::SolveResponse> expected(goals.size());
  for (size_t i = 0; i < goals.size(); ++i) ASSERT_TRUE(client_->solve(requestFor(goals[i].q0, goals[i].goal, false), &expected[i], milliseconds(10000)).ok());
  constexpr int kThreads = 8;  // as many as the benchmark uses (a thread quota once rejected some)
  std::vector<std::vector<v1::SolveResponse>> got(kThreads, std::vector<v1::SolveResponse>(goals.size()));
  std::vector<int> failures(kThreads, 0);
  std::vector<std::thread> pool;
  for (int t = 0; t < kThreads; ++t)
    pool.emplace_back([&, t] {
      ikrpc::IkClientOptions o;
      o.target = server_->address();
      auto c = std::move(IkClient::connect(o)).value();
      for (size_t k = 0; k < goals.size(); ++k) {
        const size_t i = (k + static_cast<size_t>(t) * 3) % goals.size();  // different orders
        failures[t] += !c->solve(requestFor(goals[i].q0, goals[i].goal, false), &got[t][i], milliseconds(20000)).ok();
      }
    });
  for (auto& th : pool) th.join();
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_EQ(failures[t], 0);
    for (size_t i = 0; i < goals.size(); ++i) {
      EXPECT_EQ(got[t][i].status(), expected[i].status()) << t << " " << i;
      EXPECT_TRUE(vec(got[t][i].q_final()).isApprox(vec(expected[i].q_final()), 1e-12)) << t << " " << i;
    }
  }
}

TEST_F(IkService, ModelInfoDescribesRobotAndPolicy) {
  const RobotModel& m = *test::defaultRobot();
  v1::GetModelInfoResponse info;
  ASSERT_TRUE(client_->modelInfo(&info, milliseconds(5000)).ok());
  EXPECT_EQ(info.robot_name(), m.name);
  EXPECT_EQ(info.robot_fingerprint(), m.fingerprint);
  ASSERT_EQ(info.actuated_joints_size(), m.numActuated());
  for (int a = 0; a < m.numActuated(); ++a) {
    const JointInfo& j = m.joints[m.actuated[a]];
    EXPECT_EQ(info.actuated_joints(a).name(), j.name);
    EXPECT_EQ(info.actuated_joints(a).lower(), j.lower);
    EXPECT_EQ(info.actuated_joints(a).upper(), j.upper);
  }
  ASSERT_EQ(info.end_effectors_size(), static_cast<int>(m.end_effectors.size()));
  bool right_has_policy = false;
  for (const auto& e : info.end_effectors()) {
    EXPECT_GT(e.reach_radius(), 0.1);
    if (e.name() == "right") right_has_policy = e.has_policy();
  }
  EXPECT_TRUE(right_has_policy);
  auto shipped = loadPolicy(kPolicyPath, m.fingerprint);
  ASSERT_TRUE(shipped.ok());
  EXPECT_EQ(info.policy_version(), shipped->meta().version);
  EXPECT_EQ(info.policy_fingerprint(), wire::wireFingerprintOf(shipped->meta()));
  auto bytes = readWholeFile(kPolicyPath);
  ASSERT_TRUE(bytes.ok());
  EXPECT_EQ(info.policy_checksum(), fnv1a64(bytes->data(), bytes->size()));
  EXPECT_EQ(info.policy_hand(), "right");
  EXPECT_DOUBLE_EQ(info.action_bound(), EnvConfig{}.action_bound);
  EXPECT_DOUBLE_EQ(info.control_period_s(), EnvConfig{}.control_period);
  EXPECT_EQ(info.max_batch(), 1024);
  EXPECT_DOUBLE_EQ(info.min_tolerance(), 1e-5);
  EXPECT_DOUBLE_EQ(info.max_tolerance(), 0.1);
}

TEST_F(IkService, EveryBadInputClassIsInvalidArgumentNamingTheField) {
  const RobotModel& m = *test::defaultRobot();
  const Goal g = randomGoals(5, 1)[0];
  const v1::SolveRequest ok = requestFor(g.q0, g.goal, false);
  auto with = [&](auto&& edit) {
    v1::SolveRequest r = ok;
    edit(r);
    return r;
  };
  const double nan = std::nan(""), inf = INFINITY;
  expectInvalid(with([&](auto& r) { r.mutable_goal()->set_x(nan); }), "goal.x is NaN");
  expectInvalid(with([&](auto& r) { r.mutable_goal()->set_z(-inf); }), "goal.z is infinite");
  expectInvalid(with([&](auto& r) { r.clear_goal(); }), "goal is missing");
  expectInvalid(with([&](auto& r) { r.mutable_goal()->set_x(100.0); }), "goal");  // far outside the workspace
  expectInvalid(with([&](auto& r) { r.mutable_start()->mutable_positions()->RemoveLast(); }),
                "start.positions has " + std::to_string(m.numActuated() - 1) + " values, expected " + std::to_string(m.numActuated()));
  expectInvalid(with([&](auto& r) { r.mutable_start()->add_positions(0.0); }), "start.positions has");
  expectInvalid(with([&](auto& r) { r.mutable_start()->set_positions(2, nan); }), "start.positions[2] is NaN");
  expectInvalid(with([&](auto& r) { r.mutable_start()->set_positions(0, inf); }), "start.positions[0] is infinite");
  const JointInfo& j0 = m.joints[m.actuated[0]];
  expectInvalid(with([&](auto& r) { r.mutable_start()->set_positions(0, j0.upper + 0.1); }), "start.positions[0] (" + j0.name + ")");
  expectInvalid(with([&](auto& r) { r.mutable_start()->add_joints()->set_name("x"); }), "start has both positions and joints");
  expectInvalid(with([&](auto& r) {
                  r.mutable_start()->clear_positions();
                  r.mutable_start()->add_joints()->set_name("r_wing");
                }),
                "start.joints[0].name \"r_wing\" is not an actuated joint");
  expectInvalid(with([&](auto& r) {
                  r.mutable_start()->clear_positions();
                  auto* a = r.mutable_start()->add_joints();
                  a->set_name(j0.name);
                  *r.mutable_start()->add_joints() = *a;
                }),
                "start.joints[1].name \"" + j0.name + "\" given twice");
  expectInvalid(with([&](auto& r) {
                  r.mutable_start()->clear_positions();
                  auto* a = r.mutable_start()->add_joints();
                  a->set_name(j0.name);
                  a->set_position(j0.lower - 1.0);
                }),
                "start.joints[0].position (" + j0.name + ")");
  expectInvalid(with([&](auto& r) { r.set_hand("lfet"); }), "hand \"lfet\" unknown (known: ");
  expectInvalid(with([&](auto& r) { r.clear_hand(); }), "hand is missing");
  expectInvalid(with([&](auto& r) { r.set_tolerance(0.0); }), "tolerance 0 must be in [1e-05, 0.1] m");
  expectInvalid(with([&](auto& r) { r.set_tolerance(-0.001); }), "tolerance -0.001 must be in");
  expectInvalid(with([&](auto& r) { r.set_tolerance(5.0); }), "tolerance 5 must be in");
  expectInvalid(with([&](auto& r) { r.set_tolerance(nan); }), "tolerance is NaN");
  expectInvalid(with([&](auto& r) { r.set_max_policy_steps(-1); }), "max_policy_steps -1 must be in [0, 10000]");
  expectInvalid(with([&](auto& r) { r.set_max_refine_steps(1 << 30); }), "max_refine_steps");
  // Oversized and empty batches.
  v1::SolveBatchRequest big;
  for (int i = 0; i < 1025; ++i) *big.add_queries() = ok;
  v1::SolveBatchResponse br;
  grpc::Status st = client_->solveBatch(big, &br, milliseconds(10000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(), "batch has 1025 queries, max 1024");
  st = client_->solveBatch(v1::SolveBatchRequest(), &br, milliseconds(10000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("queries"), std::string::npos);
  // Still serving.
  v1::SolveResponse r;
  EXPECT_TRUE(client_->solve(ok, &r, milliseconds(10000)).ok());
}

// Seeded random malformed requests: every answer is OK or INVALID_ARGUMENT, never a crash or an
// internal error, and the server answers a valid query afterwards.
TEST_F(IkService, SurvivesRandomMalformedRequests) {
  const RobotModel& m = *test::defaultRobot();
  const Goal g = randomGoals(6, 1)[0];
  const v1::SolveRequest ok = requestFor(g.q0, g.goal, false);
  std::mt19937_64 rng(20261213);
  auto pick = [&](int n) { return static_cast<int>(rng() % static_cast<uint64_t>(n)); };
  const double specials[] = {std::nan(""), INFINITY, -INFINITY, 0.0, -0.0, 1e308, -1e308, 1e-310, 3.0, -7.5, 0.001};
  auto anyDouble = [&] { return pick(3) == 0 ? specials[pick(11)] : std::uniform_real_distribution<double>(-2.0, 2.0)(rng); };
  const std::string names[] = {"right", "left", "", "lfet", "RIGHT", std::string(300, 'x'), "r_elbow_y", "\x01\x7f", "right "};
  int invalid = 0, answered = 0;
  for (int t = 0; t < 300; ++t) {
    v1::SolveRequest r = ok;
    r.set_max_policy_steps(pick(40));  // keep each solve short
    r.set_max_refine_steps(pick(60));
    const int edits = 1 + pick(3);
    for (int e = 0; e < edits; ++e) {
      switch (pick(10)) {
        case 0: r.mutable_goal()->set_x(anyDouble()); break;
        case 1: r.mutable_goal()->set_z(anyDouble()); break;
        case 2: r.clear_goal(); break;
        case 3: r.set_hand(names[pick(9)]); break;
        case 4: {
          auto* p = r.mutable_start()->mutable_positions();
          if (p->size() > 0 && pick(2)) p->RemoveLast();
          else p->Add(anyDouble());
          break;
        }
        case 5: if (r.start().positions_size() > 0) r.mutable_start()->set_positions(pick(r.start().positions_size()), anyDouble()); break;
        case 6: {
          r.mutable_start()->clear_positions();
          auto* j = r.mutable_start()->add_joints();
          j->set_name(pick(2) ? m.joints[m.actuated[pick(m.numActuated())]].name : names[pick(9)]);
          j->set_position(anyDouble());
          break;
        }
        case 7: r.set_tolerance(anyDouble()); break;
        case 8: r.set_max_policy_steps(static_cast<int32_t>(rng())); break;
        case 9: r.set_max_refine_steps(pick(2) ? -pick(5) : 20000 + pick(5)); break;
      }
    }
    v1::SolveResponse resp;
    const grpc::Status st = client_->solve(r, &resp, milliseconds(10000));
    ASSERT_TRUE(st.ok() || st.error_code() == grpc::StatusCode::INVALID_ARGUMENT)
        << "request " << t << ": " << ikrpc::grpcCodeName(st.error_code()) << ": " << st.error_message() << "\n" << r.DebugString();
    if (!st.ok()) {
      ++invalid;
      EXPECT_FALSE(st.error_message().empty());
      EXPECT_LT(st.error_message().size(), 1000u);
    } else {
      ++answered;
    }
  }
  EXPECT_GT(invalid, 150);  // most are malformed; some random edits stay valid
  ASSERT_TRUE(server_->running()) << server_->log();
  v1::SolveResponse resp;
  const grpc::Status st = client_->solve(ok, &resp, milliseconds(10000));
  EXPECT_TRUE(st.ok()) << st.error_message();
}

// One unary call with the request given as bytes (GenericStub), waited for with a timeout.
grpc::Status rawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method, const std::string& bytes,
                     milliseconds timeout) {
  grpc::GenericStub generic(channel);
  grpc::Slice slice(bytes.data(), bytes.size());
  grpc::ByteBuffer request(&slice, 1), response;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  grpc::CompletionQueue cq;
  auto call = generic.PrepareUnaryCall(&ctx, method, request, &cq);
  call->StartCall();
  grpc::Status st;
  call->Finish(&response, &st, reinterpret_cast<void*>(1));
  void* tag = nullptr;
  bool ok = false;
  // The call's own deadline ends it; the wait is bounded a little beyond that.
  if (cq.AsyncNext(&tag, &ok, std::chrono::system_clock::now() + timeout + milliseconds(5000)) != grpc::CompletionQueue::GOT_EVENT)
    return grpc::Status(grpc::StatusCode::UNKNOWN, "no completion from the client's queue");
  return st;
}

const std::string kSolvePath = "/poise.ik.v1.IkService/Solve";
const std::string kBatchPath = "/poise.ik.v1.IkService/SolveBatch";

// Bytes that are no request are INVALID_ARGUMENT naming the message type and the size (gRPC's own
// parsing answered INTERNAL with an empty message).
TEST_F(IkService, UnparsableBytesAreInvalidArgumentNamingTheType) {
  const std::string bytes = "\x0a\xff\xff\xff";  // field 1, a length far past the end
  grpc::Status st = rawCall(client_->channel(), kSolvePath, bytes, milliseconds(10000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_EQ(st.error_message(), "request: cannot parse poise.ik.v1.SolveRequest (4 bytes)");
  st = rawCall(client_->channel(), kBatchPath, bytes, milliseconds(10000));
  EXPECT_EQ(st.error_message(), "request: cannot parse poise.ik.v1.SolveBatchRequest (4 bytes)");
  st = rawCall(client_->channel(), "/poise.ik.v1.IkService/GetModelInfo", bytes, milliseconds(10000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_EQ(st.error_message(), "request: cannot parse poise.ik.v1.GetModelInfoRequest (4 bytes)");
  // No bytes at all is an empty request: its fields are named as missing.
  st = rawCall(client_->channel(), kSolvePath, "", milliseconds(10000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("hand is missing"), std::string::npos) << st.error_message();
}

// A solve cut by the client's deadline is DEADLINE_EXCEEDED with the best safe answer so far in
// the trailer kBestAnswerTrailer; IkClient hands it over. The goal is out of the hand's range of
// stable postures (about 12 ms of search before NOT_REACHED), so an 8 ms deadline cuts it; the
// answer can still lose the race to the client's own timer on a loaded machine, so some tries
// may come back without it, but not all.
TEST_F(IkService, DeadlineCutSolveCarriesTheBestAnswer) {
  const RobotModel& m = *test::defaultRobot();
  const Goal g{m.actuatedConfiguration(m.q_nominal), Eigen::Vector3d(-0.3, -0.3, 0.3)};
  const v1::SolveRequest req = requestFor(g.q0, g.goal, true);
  v1::SolveResponse full;
  ASSERT_TRUE(client_->solve(req, &full, milliseconds(10000)).ok());
  ASSERT_EQ(full.status(), v1::NOT_REACHED);
  int with_answer = 0;
  for (int t = 0; t < 20 && with_answer < 3; ++t) {
    v1::SolveResponse r;
    const grpc::Status st = client_->solve(req, &r, milliseconds(8));
    ASSERT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << t << ": " << st.error_message();
    if (r.status() == v1::SOLVE_STATUS_UNSPECIFIED) continue;  // the client's timer won
    ++with_answer;
    EXPECT_NE(st.error_message().find("poise-best-answer-bin"), std::string::npos) << st.error_message();
    EXPECT_EQ(r.status(), v1::NOT_REACHED);
    EXPECT_GT(r.final_error(), 0.001);
    ASSERT_EQ(r.q_final_size(), m.numActuated());
    if (r.trajectory_size() > 0) expectTrajectorySafe(g, r);
  }
  EXPECT_GT(with_answer, 0) << "no deadline-cut answer carried the trailer in 20 tries";
  // A batch cut by its deadline: the answers so far, in order, in the same trailer.
  v1::SolveBatchRequest batch;
  for (int i = 0; i < 64; ++i) *batch.add_queries() = requestFor(g.q0, g.goal, false);
  int batch_answers = 0;
  for (int t = 0; t < 10 && batch_answers == 0; ++t) {
    v1::SolveBatchResponse br;
    const grpc::Status st = client_->solveBatch(batch, &br, milliseconds(40));
    ASSERT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
    if (br.results_size() == 0) continue;
    ++batch_answers;
    EXPECT_LE(br.results_size(), 64);
    EXPECT_EQ(br.results(0).status(), v1::NOT_REACHED) << br.results(0).message();
    EXPECT_EQ(br.results(0).q_final_size(), m.numActuated());
    const v1::SolveResponse& last = br.results(br.results_size() - 1);
    EXPECT_TRUE(last.status() == v1::NOT_REACHED || last.message() == "not solved: the deadline passed first") << last.DebugString();
  }
  EXPECT_GT(batch_answers, 0) << "no deadline-cut batch carried the trailer in 10 tries";
}

// Resident memory of a process (VmRSS, kB), -1 when unreadable.
long residentKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

// Seeded fuzzing of a server of its own (--max-batch 8): random bytes, truncated valid messages,
// NaN / infinite / huge numbers, oversized batches and 1 ms deadlines, each answered with the
// status its class must get (INVALID_ARGUMENT with a message, DEADLINE_EXCEEDED, or OK only where
// the bytes left still make a valid request), never INTERNAL or UNKNOWN; the server stays up,
// answers a good query afterwards, and its resident memory grows by less than 64 MB.
TEST(IkServiceFuzz, EveryClassGetsItsStatusAndMemoryStaysBounded) {
  auto server = startServer({"--max-batch", "8"}, "fuzz");
  ASSERT_NE(server, nullptr);
  auto client = clientFor(server->address());
  const std::shared_ptr<grpc::Channel> channel = client->channel();
  const std::vector<Goal> goals = randomGoals(515, 16);
  std::mt19937_64 rng(0x5eed);
  auto pick = [&](int n) { return static_cast<int>(rng() % static_cast<uint64_t>(n)); };
  const double bad_numbers[] = {std::nan(""), -std::nan(""), INFINITY, -INFINITY, 1e308, -1e308, DBL_MAX};
  std::map<std::string, int> counts;  // class -> calls, for the log
  auto expectInvalid = [&](const grpc::Status& st, const std::string& what) {
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << what << ": " << ikrpc::grpcCodeName(st.error_code()) << " " << st.error_message();
    EXPECT_FALSE(st.error_message().empty()) << what;
  };
  auto once = [&](int t) {
    const Goal& g = goals[static_cast<size_t>(pick(static_cast<int>(goals.size())))];
    v1::SolveRequest ok = requestFor(g.q0, g.goal, false);
    ok.set_max_refine_steps(200);  // bounded work per valid query
    switch (t % 6) {
      case 0: {  // random bytes
        std::string bytes(static_cast<size_t>(pick(300)), '\0');
        for (char& c : bytes) c = static_cast<char>(rng());
        const bool batch = pick(2);
        const grpc::Status st = rawCall(channel, batch ? kBatchPath : kSolvePath, bytes, milliseconds(10000));
        expectInvalid(st, "random bytes #" + std::to_string(t));
        ++counts["random bytes"];
        break;
      }
      case 1: {  // a valid request cut short
        const bool batch = pick(2);
        std::string whole;
        if (batch) {
          v1::SolveBatchRequest b;
          for (int i = 0, n = 1 + pick(4); i < n; ++i) *b.add_queries() = ok;
          whole = b.SerializeAsString();
        } else {
          whole = ok.SerializeAsString();
        }
        const std::string cut = whole.substr(0, static_cast<size_t>(pick(static_cast<int>(whole.size()))));
        // What the prefix still says decides the answer: a parse failure is named; a prefix that
        // parses into a complete query is solved.
        v1::SolveRequest one;
        v1::SolveBatchRequest many;
        const bool parses = batch ? many.ParseFromString(cut) : one.ParseFromString(cut);
        const grpc::Status st = rawCall(channel, batch ? kBatchPath : kSolvePath, cut, milliseconds(10000));
        const std::string what = "truncated " + std::string(batch ? "batch" : "request") + " at " + std::to_string(cut.size()) + " of " +
                                 std::to_string(whole.size());
        if (!parses) {
          expectInvalid(st, what);
          EXPECT_NE(st.error_message().find(batch ? "cannot parse poise.ik.v1.SolveBatchRequest" : "cannot parse poise.ik.v1.SolveRequest"),
                    std::string::npos) << what << ": " << st.error_message();
        } else {
          const auto complete = [&](const v1::SolveRequest& r) {
            return r.hand() == "right" && r.has_goal() && r.start().positions_size() == g.q0.size();
          };
          bool valid = batch ? many.queries_size() > 0 : complete(one);
          for (const auto& q : many.queries()) valid = valid && complete(q);
          if (valid) EXPECT_TRUE(st.ok()) << what << ": " << st.error_message();
          else expectInvalid(st, what);
        }
        ++counts["truncated"];
        break;
      }
      case 2: {  // NaN, infinite or huge numbers
        v1::SolveRequest r = ok;
        const double v = bad_numbers[pick(7)];
        switch (pick(5)) {
          case 0: r.mutable_goal()->set_x(v); break;
          case 1: r.mutable_goal()->set_z(v); break;
          case 2: r.mutable_start()->set_positions(pick(r.start().positions_size()), v); break;
          case 3: r.set_tolerance(v); break;
          case 4: {
            r.mutable_start()->clear_positions();
            auto* j = r.mutable_start()->add_joints();
            j->set_name(test::defaultRobot()->joints[test::defaultRobot()->actuated[0]].name);
            j->set_position(v);
            break;
          }
        }
        v1::SolveResponse resp;
        expectInvalid(client->solve(r, &resp, milliseconds(10000)), "bad number " + std::to_string(v) + " in " + r.ShortDebugString());
        ++counts["bad numbers"];
        break;
      }
      case 3: {  // more queries than --max-batch
        v1::SolveBatchRequest b;
        const int n = 9 + pick(24);
        for (int i = 0; i < n; ++i) *b.add_queries() = ok;
        v1::SolveBatchResponse resp;
        const grpc::Status st = client->solveBatch(b, &resp, milliseconds(10000));
        expectInvalid(st, "batch of " + std::to_string(n));
        EXPECT_EQ(st.error_message(), "batch has " + std::to_string(n) + " queries, max 8");
        ++counts["oversized batch"];
        break;
      }
      case 4: {  // a 1 ms deadline: never enough for a solve (its planning deadline is 2 ms earlier)
        grpc::Status st;
        if (pick(2)) {
          v1::SolveResponse resp;
          st = client->solve(ok, &resp, milliseconds(1));
          EXPECT_NE(resp.status(), v1::REACHED);  // an answer from the trailer is never complete
        } else {
          v1::SolveBatchRequest b;
          for (int i = 0; i < 4; ++i) *b.add_queries() = ok;
          v1::SolveBatchResponse resp;
          st = client->solveBatch(b, &resp, milliseconds(1));
        }
        EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << ikrpc::grpcCodeName(st.error_code()) << " " << st.error_message();
        ++counts["1 ms deadline"];
        break;
      }
      case 5: {  // a good query, so that the mix keeps the solver busy too
        v1::SolveResponse resp;
        const grpc::Status st = client->solve(ok, &resp, milliseconds(10000));
        EXPECT_TRUE(st.ok()) << st.error_message();
        ++counts["valid"];
        break;
      }
    }
  };
  for (int t = 0; t < 300; ++t) once(t);  // warm-up: thread pool, arenas, connections
  const long rss0 = residentKb(server->pid());
  ASSERT_GT(rss0, 0);
  const auto t0 = std::chrono::steady_clock::now();
  for (int t = 300; t < 3300 && !::testing::Test::HasFatalFailure(); ++t) once(t);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const long rss1 = residentKb(server->pid());
  std::printf("3000 fuzz calls in %.1f s; server VmRSS %ld -> %ld kB;", secs, rss0, rss1);
  for (const auto& [k, n] : counts) std::printf(" %s %d,", k.c_str(), n);
  std::printf("\n");
  EXPECT_LT(rss1 - rss0, 64 * 1024) << "resident memory grew from " << rss0 << " to " << rss1 << " kB";
  ASSERT_TRUE(server->running()) << server->log();
  v1::SolveResponse resp;
  const grpc::Status st = client->solve(requestFor(goals[0].q0, goals[0].goal, false), &resp, milliseconds(10000));
  EXPECT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

TEST_F(IkService, DeadlineIsHonoured) {
  const std::vector<Goal> goals = randomGoals(31, 64);
  v1::SolveBatchRequest batch;
  for (int rep = 0; rep < 16; ++rep)
    for (const Goal& g : goals) *batch.add_queries() = requestFor(g.q0, g.goal, false);  // 1024 solves: seconds of work
  v1::SolveBatchResponse br;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status st = client_->solveBatch(batch, &br, milliseconds(50));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(2));
  // The server stopped working on it: a fresh query is answered at once.
  v1::SolveResponse r;
  const auto t1 = std::chrono::steady_clock::now();
  EXPECT_TRUE(client_->solve(batch.queries(0), &r, milliseconds(10000)).ok());
  EXPECT_LT(std::chrono::steady_clock::now() - t1, std::chrono::seconds(2));
}

TEST_F(IkService, HealthAnswersServing) {
  auto channel = client_->channel();
  auto health = grpc::health::v1::Health::NewStub(channel);
  for (const std::string service : {"", "poise.ik.v1.IkService"}) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(service);
    grpc::health::v1::HealthCheckResponse resp;
    const grpc::Status st = health->Check(&ctx, req, &resp);
    ASSERT_TRUE(st.ok()) << service << ": " << st.error_message();
    EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING) << service;
  }
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
  grpc::health::v1::HealthCheckRequest req;
  req.set_service("no.such.Service");
  grpc::health::v1::HealthCheckResponse resp;
  EXPECT_EQ(health->Check(&ctx, req, &resp).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(IkService, ReflectionListsAndDescribesTheService) {
  namespace refl = grpc::reflection::v1alpha;
  auto stub = refl::ServerReflection::NewStub(client_->channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
  auto stream = stub->ServerReflectionInfo(&ctx);
  refl::ServerReflectionRequest list;
  list.set_list_services("");
  ASSERT_TRUE(stream->Write(list));
  refl::ServerReflectionResponse resp;
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_list_services_response());
  std::vector<std::string> services;
  for (const auto& s : resp.list_services_response().service()) services.push_back(s.name());
  for (const char* want : {"poise.ik.v1.IkService", "grpc.health.v1.Health", "grpc.reflection.v1alpha.ServerReflection"})
    EXPECT_NE(std::find(services.begin(), services.end(), want), services.end()) << want << " not listed";
  refl::ServerReflectionRequest sym;
  sym.set_file_containing_symbol("poise.ik.v1.IkService");
  ASSERT_TRUE(stream->Write(sym));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_file_descriptor_response()) << resp.DebugString();
  bool found = false;
  for (const std::string& bytes : resp.file_descriptor_response().file_descriptor_proto()) {
    google::protobuf::FileDescriptorProto fd;
    ASSERT_TRUE(fd.ParseFromString(bytes));
    if (fd.package() != "poise.ik.v1") continue;
    for (const auto& s : fd.service()) {
      if (s.name() != "IkService") continue;
      found = true;
      std::vector<std::string> methods;
      for (const auto& mth : s.method()) methods.push_back(mth.name());
      EXPECT_EQ(methods, (std::vector<std::string>{"Solve", "SolveBatch", "GetModelInfo"}));
    }
  }
  EXPECT_TRUE(found);
  // By file name, with its imports; an unknown symbol is an error response, the stream goes on.
  refl::ServerReflectionRequest by_name;
  by_name.set_file_by_filename("proto/ik_service.proto");
  ASSERT_TRUE(stream->Write(by_name));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_file_descriptor_response()) << resp.DebugString();
  EXPECT_GE(resp.file_descriptor_response().file_descriptor_proto_size(), 1);
  refl::ServerReflectionRequest unknown;
  unknown.set_file_containing_symbol("no.such.Symbol");
  ASSERT_TRUE(stream->Write(unknown));
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_error_response()) << resp.DebugString();
  EXPECT_EQ(resp.error_response().error_code(), static_cast<int>(grpc::StatusCode::NOT_FOUND));
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

// ---- the CLI and the Python client against the plain server ----

struct CommandResult {
  int code = -1;
  std::string out;
};
CommandResult runCommand(const std::string& cmd) {
  CommandResult r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

TEST_F(IkService, PoiseIkCli) {
  const std::string cli = std::string(POISE_BIN_DIR) + "/poise ik --server " + server_->address();
  CommandResult r = runCommand(cli + " --hand right --goal 0.15 -0.12 0.55 --json --timeout-ms 10000");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["status"] == "REACHED" || j["status"] == "NOT_REACHED") << r.out;
  EXPECT_EQ(j["q_final"].size(), static_cast<size_t>(test::defaultRobot()->numActuated()));
  // Server-side bad input: exit 2, one line naming the field.
  r = runCommand(cli + " --hand lfet --goal 0.15 -0.12 0.55");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("INVALID_ARGUMENT: hand \"lfet\" unknown"), std::string::npos) << r.out;
  r = runCommand(cli + " --hand right --goal 0.15 -0.12 0.55 --start nope=0.1");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("start.joints[0].name \"nope\""), std::string::npos) << r.out;
  // Flag errors: exit 2 naming the flag.
  r = runCommand(cli + " --hand right --goal 0.15 nan 0.55");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--goal Y"), std::string::npos) << r.out;
  r = runCommand(cli + " --hand right --goal 0.15 0.1");
  EXPECT_EQ(r.code, 2) << r.out;
  // A deadline that cuts the solve short: the best safe answer so far, printed, and exit 1 (the
  // client's own timer may win a try: then there is no answer to print).
  bool printed = false;
  for (int t = 0; t < 20 && !printed; ++t) {
    r = runCommand(cli + " --hand right --goal -0.3 -0.3 0.3 --json --timeout-ms 8");
    EXPECT_EQ(r.code, 1) << r.out;
    const size_t brace = r.out.find('{');
    if (brace == std::string::npos) continue;
    const auto cut = nlohmann::json::parse(r.out.substr(brace));
    EXPECT_TRUE(cut["deadline_exceeded"].get<bool>()) << r.out;
    EXPECT_EQ(cut["status"], "NOT_REACHED") << r.out;
    EXPECT_NE(r.out.find("the best safe answer so far follows"), std::string::npos) << r.out;
    printed = true;
  }
  EXPECT_TRUE(printed) << "no deadline-cut answer in 20 tries";
  // A gRPC error that is not bad input (no server there): exit 1 with the code.
  r = runCommand(std::string(POISE_BIN_DIR) + "/poise ik --server 127.0.0.1:1 --hand right --goal 0.15 -0.12 0.55 --timeout-ms 2000");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_TRUE(r.out.find("UNAVAILABLE") != std::string::npos || r.out.find("DEADLINE_EXCEEDED") != std::string::npos) << r.out;
}

TEST_F(IkService, PythonExampleClient) {
  if (runCommand("/usr/bin/python3 -c 'import grpc, grpc_tools'").code != 0) GTEST_SKIP() << "/usr/bin/python3 lacks grpc / grpc_tools";
  const std::string script = std::string(POISE_SOURCE_DIR) + "/examples/python/ik_client.py";
  const CommandResult r = runCommand("/usr/bin/python3 " + script + " --server " + server_->address() + " --hand right --goal 0.15 -0.12 0.55 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const size_t brace = r.out.find('{');
  ASSERT_NE(brace, std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(brace));
  EXPECT_TRUE(j["status"] == "REACHED" || j["status"] == "NOT_REACHED") << r.out;
  EXPECT_EQ(j["robot"], test::defaultRobot()->name);
  const CommandResult bad = runCommand("/usr/bin/python3 " + script + " --server " + server_->address() + " --hand lfet --goal 0.15 -0.12 0.55");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("INVALID_ARGUMENT"), std::string::npos) << bad.out;
}

// ---- servers of their own ----

TEST(IkServiceAuth, BearerToken) {
  const std::string token_file = tempDir() + "/token";
  {
    std::ofstream(token_file) << "s3cret-token\n";
  }
  auto server = startServer({"--token-file", token_file}, "auth");
  ASSERT_NE(server, nullptr);
  v1::GetModelInfoResponse info;
  grpc::Status st = clientFor(server->address())->modelInfo(&info, milliseconds(5000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED) << st.error_message();
  st = clientFor(server->address(), "wrong")->modelInfo(&info, milliseconds(5000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED) << st.error_message();
  const Goal g = randomGoals(8, 1)[0];
  v1::SolveResponse resp;
  st = clientFor(server->address(), "wrong")->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(5000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  auto good = clientFor(server->address(), "s3cret-token");
  EXPECT_TRUE(good->modelInfo(&info, milliseconds(5000)).ok());
  st = good->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000));
  EXPECT_TRUE(st.ok()) << st.error_message();
  // The scheme is case-insensitive (RFC 7235); another scheme is refused naming what is expected.
  auto stub = v1::IkService::NewStub(clientFor(server->address())->channel());
  auto modelInfoWith = [&](const std::string& header) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
    ctx.AddMetadata("authorization", header);
    v1::GetModelInfoResponse r;
    return stub->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &r);
  };
  for (const char* header : {"bearer s3cret-token", "BEARER s3cret-token", "Bearer   s3cret-token"}) {
    const grpc::Status raw = modelInfoWith(header);
    EXPECT_TRUE(raw.ok()) << header << ": " << raw.error_message();
  }
  const grpc::Status basic = modelInfoWith("Basic s3cret-token");
  EXPECT_EQ(basic.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_NE(basic.error_message().find("Bearer"), std::string::npos) << basic.error_message();
  // Health stays open without a token.
  auto health = grpc::health::v1::Health::NewStub(clientFor(server->address())->channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
  grpc::health::v1::HealthCheckResponse hr;
  EXPECT_TRUE(health->Check(&ctx, grpc::health::v1::HealthCheckRequest(), &hr).ok());
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// A corrupt policy file (one flipped byte: the checksum fails) is bad input: exit 2, naming the file.
TEST(IkServiceStartup, CorruptPolicyFileIsBadInput) {
  const std::string path = tempDir() + "/flipped.bin";
  {
    std::ifstream in(kPolicyPath, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    ASSERT_GT(bytes.size(), 1000u);
    bytes[bytes.size() / 3] ^= 0x01;
    std::ofstream(path, std::ios::binary) << bytes;
  }
  const CommandResult r = runCommand(std::string(POISE_BIN_DIR) + "/poise-ik-server --port 0 --policy " + path);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find(path), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("checksum"), std::string::npos) << r.out;
}

// A non-loopback listen address without TLS and a token is refused before anything binds (exit 2,
// naming --insecure); loopback needs neither (every other test here serves 127.0.0.1 plainly).
TEST(IkServiceAuth, NonLoopbackNeedsTlsAndTokenOrInsecure) {
  for (const char* listen : {"0.0.0.0:0", "[::]:0", "10.231.9.1:0"}) {
    const CommandResult r = runCommand(std::string(POISE_BIN_DIR) + "/poise-ik-server --listen " + listen);
    EXPECT_EQ(r.code, 2) << listen << ": " << r.out;
    EXPECT_NE(r.out.find("--insecure"), std::string::npos) << r.out;
  }
  // A token alone is not enough (plaintext would carry it), TLS alone neither; the flag is named.
  const CommandResult token_only = runCommand(std::string(POISE_BIN_DIR) + "/poise-ik-server --listen 0.0.0.0:0 --token t");
  EXPECT_EQ(token_only.code, 2) << token_only.out;
  EXPECT_NE(token_only.out.find("plaintext"), std::string::npos) << token_only.out;
}

TEST(IkServiceTls, SelfSignedCertificate) {
  if (runCommand("openssl version").code != 0) GTEST_SKIP() << "openssl CLI not installed";
  const std::string key = tempDir() + "/key.pem", cert = tempDir() + "/cert.pem";
  const CommandResult gen = runCommand("openssl req -x509 -newkey rsa:2048 -nodes -keyout " + key + " -out " + cert +
                             " -days 1 -subj /CN=localhost -addext subjectAltName=DNS:localhost,IP:127.0.0.1");
  ASSERT_EQ(gen.code, 0) << gen.out;
  auto server = startServer({"--tls-cert", cert, "--tls-key", key, "--token", "tls-token"}, "tls");
  ASSERT_NE(server, nullptr);
  v1::GetModelInfoResponse info;
  auto tls = clientFor(server->address(), "tls-token", cert);
  grpc::Status st = tls->modelInfo(&info, milliseconds(10000));
  EXPECT_TRUE(st.ok()) << ikrpc::grpcCodeName(st.error_code()) << ": " << st.error_message();
  const Goal g = randomGoals(9, 1)[0];
  v1::SolveResponse resp;
  st = tls->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000));
  EXPECT_TRUE(st.ok()) << st.error_message();
  // Plaintext to a TLS port fails; TLS with the wrong token is still UNAUTHENTICATED.
  st = clientFor(server->address(), "tls-token")->modelInfo(&info, milliseconds(2000));
  EXPECT_FALSE(st.ok());
  st = clientFor(server->address(), "nope", cert)->modelInfo(&info, milliseconds(5000));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  // The Python client over TLS.
  if (runCommand("/usr/bin/python3 -c 'import grpc, grpc_tools'").code == 0) {
    const CommandResult py = runCommand("/usr/bin/python3 " + std::string(POISE_SOURCE_DIR) + "/examples/python/ik_client.py --server " +
                                        server->address() + " --tls-ca " + cert + " --token tls-token --hand right --goal 0.15 -0.12 0.55");
    EXPECT_EQ(py.code, 0) << py.out;
  }
  // The CLI over TLS.
  const CommandResult cli = runCommand(std::string(POISE_BIN_DIR) + "/poise ik --server " + server->address() + " --tls-ca " + cert +
                             " --token tls-token --hand right --goal 0.15 -0.12 0.55 --json");
  EXPECT_EQ(cli.code, 0) << cli.out;
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// Polls GetModelInfo until `pred` holds or the timeout passes (the reload is asynchronous).
bool waitForInfo(IkClient& c, const std::function<bool(const v1::GetModelInfoResponse&)>& pred, milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    v1::GetModelInfoResponse info;
    if (c.modelInfo(&info, milliseconds(2000)).ok() && pred(info)) return true;
    std::this_thread::sleep_for(milliseconds(50));
  }
  return false;
}

Policy withVersion(const Policy& p, uint64_t version) {
  PolicyMeta meta = p.meta();
  meta.version = version;
  auto q = Policy::fromLayers(meta, p.layers());
  EXPECT_TRUE(q.ok());
  return std::move(q).value();
}

TEST(IkServiceReload, PolicyFileWatch) {
  auto shipped = loadPolicy(kPolicyPath, test::defaultRobot()->fingerprint);
  ASSERT_TRUE(shipped.ok());
  const std::string path = tempDir() + "/watched_policy.bin";
  ASSERT_TRUE(savePolicy(*shipped, path).ok());
  auto server = startServer({"--policy", path, "--policy-watch"}, "watch");
  ASSERT_NE(server, nullptr);
  auto c = clientFor(server->address());
  const uint64_t v0 = shipped->meta().version;
  ASSERT_TRUE(waitForInfo(*c, [&](const auto& i) { return i.policy_version() == v0; }, milliseconds(5000)));
  // A corrupt file (atomic rename of garbage) is rejected; the old policy keeps serving.
  ASSERT_TRUE(writeFileAtomically(path, "POISEPOL this is not a policy").ok());
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (server->log().find("new policy file rejected") == std::string::npos && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(milliseconds(50));
  ASSERT_NE(server->log().find("new policy file rejected"), std::string::npos) << server->log();
  v1::GetModelInfoResponse info;
  ASSERT_TRUE(c->modelInfo(&info, milliseconds(5000)).ok());
  EXPECT_EQ(info.policy_version(), v0);
  EXPECT_EQ(info.policy_reloads(), 0u);
  const Goal g = randomGoals(12, 1)[0];
  v1::SolveResponse resp;
  EXPECT_TRUE(c->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000)).ok());
  EXPECT_EQ(resp.policy_version(), v0);
  // A valid new file is taken.
  ASSERT_TRUE(savePolicy(withVersion(*shipped, v0 + 1000), path).ok());
  EXPECT_TRUE(waitForInfo(*c, [&](const auto& i) { return i.policy_version() == v0 + 1000; }, milliseconds(5000)));
  EXPECT_TRUE(c->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000)).ok());
  EXPECT_EQ(resp.policy_version(), v0 + 1000);
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// The documented way to follow a new `fast` run (docs/ik_service.md): the residual policy (the
// learner's robot, `guarded` layout and sizes) with --follow-any, which takes the run's first
// weights whatever their version, then newer ones only.
TEST(IkServiceReload, FollowsTheDdsWeightsTopic) {
  const std::string residual_path = std::string(POISE_MODELS_DIR) + "/poise_fast_residual_policy.bin";
  auto shipped = loadPolicy(residual_path, test::defaultRobot()->fingerprint);
  ASSERT_TRUE(shipped.ok());
  // Domains 20..37: users' runs without --domain take 0..17, the replay-restart launcher tests 18
  // and 19, the lineage test below 38, the
  // launcher's busy-domain test 39, the DDS integration test 40..214 and 216, the DDS network test
  // 215, the launcher tests 217..232; the weights this test publishes (the shipped policy's
  // fingerprint) would reach their actors when ctest runs them side by side.
  const uint32_t domain = 20 + static_cast<uint32_t>(::getpid() % 18);
  auto server = startServer({"--policy", residual_path, "--follow-training", "--follow-any", "--domain", std::to_string(domain)}, "dds");
  ASSERT_NE(server, nullptr);
  auto participant = dds::Participant::create(domain);
  ASSERT_TRUE(participant.ok()) << participant.status().message();
  auto writer = dds::Writer::create<poise_wire_PolicyWeights>(**participant);
  ASSERT_TRUE(writer.ok()) << writer.status().message();
  ASSERT_TRUE((*writer)->waitForReaders(1, milliseconds(10000)).ok());
  auto c = clientFor(server->address());
  // A new learner's first weights (version 3, far below the shipped file's) replace the file's.
  {
    const Policy first = withVersion(*shipped, 3);
    const std::vector<uint8_t> first_bytes = encodePolicy(first);
    poise_wire_PolicyWeights first_msg;
    wire::weightsToWire(first_bytes, first.meta(), 3, &first_msg);
    ASSERT_TRUE((*writer)->write(&first_msg).ok());
    EXPECT_TRUE(waitForInfo(*c, [&](const auto& i) { return i.policy_version() == 3 && i.policy_reloads() == 1; }, milliseconds(10000)))
        << server->log();
  }
  const uint64_t v = shipped->meta().version + 5000;
  const Policy next = withVersion(*shipped, v);
  const std::vector<uint8_t> bytes = encodePolicy(next);
  poise_wire_PolicyWeights msg;
  wire::weightsToWire(bytes, next.meta(), 1, &msg);
  ASSERT_TRUE((*writer)->write(&msg).ok());
  EXPECT_TRUE(waitForInfo(*c, [&](const auto& i) { return i.policy_version() == v && i.policy_reloads() == 2; }, milliseconds(10000)))
      << server->log();
  // Then an older version from the topic is ignored.
  const Policy old = withVersion(*shipped, 7);
  const std::vector<uint8_t> old_bytes = encodePolicy(old);
  wire::weightsToWire(old_bytes, old.meta(), 1, &msg);
  ASSERT_TRUE((*writer)->write(&msg).ok());
  std::this_thread::sleep_for(milliseconds(300));
  v1::GetModelInfoResponse info;
  ASSERT_TRUE(c->modelInfo(&info, milliseconds(5000)).ok());
  EXPECT_EQ(info.policy_version(), v);
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}


// ---- streams: reflection and health watches beside the unary IK calls ----

namespace refl = grpc::reflection::v1alpha;
using ReflectionStream = grpc::ClientReaderWriter<refl::ServerReflectionRequest, refl::ServerReflectionResponse>;

// A reflection stream that asked list_services once and then stays open without a word, as an
// idle client (or an attacker) leaves it; its deadline bounds it.
struct IdleReflection {
  grpc::ClientContext ctx;
  std::unique_ptr<ReflectionStream> stream;
  bool answered = false;
  grpc::Status status;  // when not answered: how the server ended the stream
  void close() {
    if (!answered) return;
    ctx.TryCancel();
    status = stream->Finish();
    answered = false;
  }
};

std::unique_ptr<IdleReflection> openIdleReflection(refl::ServerReflection::Stub& stub, milliseconds life, const std::string& token = "") {
  auto s = std::make_unique<IdleReflection>();
  s->ctx.set_deadline(std::chrono::system_clock::now() + life);
  if (!token.empty()) s->ctx.AddMetadata("authorization", "Bearer " + token);
  s->stream = stub.ServerReflectionInfo(&s->ctx);
  refl::ServerReflectionRequest list;
  list.set_list_services("");
  refl::ServerReflectionResponse resp;
  s->answered = s->stream->Write(list) && s->stream->Read(&resp) && resp.has_list_services_response();
  if (!s->answered) s->status = s->stream->Finish();
  return s;
}

// Idle reflection streams and health watches must not starve the unary IK calls. grpc++_reflection
// is a sync-server service: each open stream held one of the server's threads, and with 128 of them
// (the quota is 96 threads at --threads 2) every Solve was RESOURCE_EXHAUSTED "Server Threadpool
// Exhausted", token or not, until they closed. --threads 2 makes the count independent of the cores.
TEST(IkServiceStreams, IdleReflectionStreamsAndHealthWatchesDoNotStarveSolve) {
  auto server = startServer({"--threads", "2"}, "streams");
  ASSERT_NE(server, nullptr);
  auto client = clientFor(server->address());
  auto stub = refl::ServerReflection::NewStub(client->channel());
  constexpr int kStreams = 128, kWatches = 64;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::unique_ptr<IdleReflection>> streams;
  int answered = 0;
  for (int i = 0; i < kStreams; ++i) {
    streams.push_back(openIdleReflection(*stub, milliseconds(60000)));
    const IdleReflection& s = *streams.back();
    answered += s.answered;
    // A refused stream says what is exhausted (not the thread pool: streams hold no thread).
    if (!s.answered) {
      EXPECT_EQ(s.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << i << ": " << s.status.error_message();
      EXPECT_NE(s.status.error_message().find("reflection streams"), std::string::npos) << i << ": " << s.status.error_message();
    }
  }
  auto health = grpc::health::v1::Health::NewStub(client->channel());
  std::vector<std::unique_ptr<grpc::ClientContext>> watch_ctx;
  std::vector<std::unique_ptr<grpc::ClientReader<grpc::health::v1::HealthCheckResponse>>> watches;
  int watching = 0;
  for (int i = 0; i < kWatches; ++i) {
    watch_ctx.push_back(std::make_unique<grpc::ClientContext>());
    watch_ctx.back()->set_deadline(std::chrono::system_clock::now() + milliseconds(60000));
    watches.push_back(health->Watch(watch_ctx.back().get(), grpc::health::v1::HealthCheckRequest()));
    grpc::health::v1::HealthCheckResponse hr;
    watching += watches.back()->Read(&hr) && hr.status() == grpc::health::v1::HealthCheckResponse::SERVING;
  }
  const double open_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GT(answered, 0);
  EXPECT_EQ(watching, kWatches);
  // With all of them open, the unary calls answer (each on a fresh channel too: a new connection).
  const std::vector<Goal> goals = randomGoals(21, 4);
  int ok = 0;
  double worst_ms = 0.0;
  for (const Goal& g : goals) {
    const std::unique_ptr<IkClient> fresh = clientFor(server->address());
    for (IkClient* c : {client.get(), fresh.get()}) {
      v1::SolveResponse resp;
      const auto s0 = std::chrono::steady_clock::now();
      const grpc::Status st = c->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000));
      worst_ms = std::max(worst_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - s0).count());
      EXPECT_TRUE(st.ok()) << ikrpc::grpcCodeName(st.error_code()) << ": " << st.error_message();
      ok += st.ok();
    }
  }
  v1::GetModelInfoResponse info;
  const grpc::Status st = client->modelInfo(&info, milliseconds(5000));
  EXPECT_TRUE(st.ok()) << ikrpc::grpcCodeName(st.error_code()) << ": " << st.error_message();
  std::printf("%d reflection streams opened in %.2f s (%d answered, %d refused), %d health watches; %d of %zu Solve OK, slowest %.1f ms\n",
              kStreams, open_s, answered, kStreams - answered, watching, ok, 2 * goals.size(), worst_ms);
  for (auto& s : streams) s->close();
  for (size_t i = 0; i < watches.size(); ++i) {
    watch_ctx[i]->TryCancel();
    watches[i]->Finish();
  }
  // The slots are free again once the server has seen the streams end (asynchronously).
  bool reopened = false;
  for (int t = 0; t < 50 && !reopened; ++t) {
    auto again = openIdleReflection(*stub, milliseconds(5000));
    reopened = again->answered;
    again->close();
    if (!reopened) std::this_thread::sleep_for(milliseconds(100));
  }
  EXPECT_TRUE(reopened);
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// The cap and the idle limit: with --max-reflection-streams 2 a third stream is refused at once,
// RESOURCE_EXHAUSTED naming what is exhausted and the flag; a stream without a request for
// --reflection-idle-ms is ended by the server, which frees its slot; one that keeps asking stays.
TEST(IkServiceStreams, ReflectionStreamCapAndIdleLimit) {
  auto server = startServer({"--max-reflection-streams", "2", "--reflection-idle-ms", "500"}, "stream_cap");
  ASSERT_NE(server, nullptr);
  auto client = clientFor(server->address());
  auto stub = refl::ServerReflection::NewStub(client->channel());
  auto idle = openIdleReflection(*stub, milliseconds(10000));
  ASSERT_TRUE(idle->answered) << idle->status.error_message();
  const auto idle_since = std::chrono::steady_clock::now();
  auto busy = openIdleReflection(*stub, milliseconds(10000));
  ASSERT_TRUE(busy->answered) << busy->status.error_message();
  auto third = openIdleReflection(*stub, milliseconds(10000));
  ASSERT_FALSE(third->answered);
  EXPECT_EQ(third->status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << third->status.error_message();
  EXPECT_NE(third->status.error_message().find("2 reflection streams open"), std::string::npos) << third->status.error_message();
  EXPECT_NE(third->status.error_message().find("--max-reflection-streams"), std::string::npos) << third->status.error_message();
  // The idle one is ended by the server (its Read returns), while the busy one asks every 150 ms.
  double idle_closed_s = -1.0;
  std::thread reader([&] {
    refl::ServerReflectionResponse r;
    if (!idle->stream->Read(&r)) idle_closed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - idle_since).count();
  });
  int busy_answers = 0;
  for (int i = 0; i < 8; ++i) {
    std::this_thread::sleep_for(milliseconds(150));
    refl::ServerReflectionRequest list;
    list.set_list_services("");
    refl::ServerReflectionResponse r;
    busy_answers += busy->stream->Write(list) && busy->stream->Read(&r) && r.has_list_services_response();
  }
  reader.join();  // bounded by the stream's 10 s deadline
  EXPECT_EQ(busy_answers, 8);
  const grpc::Status ended = idle->stream->Finish();
  idle->answered = false;
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << ended.error_message();
  EXPECT_NE(ended.error_message().find("idle"), std::string::npos) << ended.error_message();
  EXPECT_GE(idle_closed_s, 0.45);
  EXPECT_LT(idle_closed_s, 3.0);
  std::printf("idle reflection stream ended after %.2f s (limit 0.5 s): %s\n", idle_closed_s, ended.error_message().c_str());
  // Its slot is free: a new stream is answered.
  auto again = openIdleReflection(*stub, milliseconds(10000));
  EXPECT_TRUE(again->answered) << again->status.error_message();
  again->close();
  busy->close();
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// With a token, a reflection stream needs it too (an open stream holds one of the capped slots);
// health stays open for probes.
TEST(IkServiceStreams, ReflectionNeedsTheTokenWhenOneIsSet) {
  auto server = startServer({"--token", "refl-token"}, "stream_token");
  ASSERT_NE(server, nullptr);
  auto client = clientFor(server->address());
  auto stub = refl::ServerReflection::NewStub(client->channel());
  auto without = openIdleReflection(*stub, milliseconds(5000));
  EXPECT_FALSE(without->answered);
  EXPECT_EQ(without->status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << without->status.error_message();
  auto wrong = openIdleReflection(*stub, milliseconds(5000), "nope");
  EXPECT_EQ(wrong->status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << wrong->status.error_message();
  auto with = openIdleReflection(*stub, milliseconds(5000), "refl-token");
  EXPECT_TRUE(with->answered) << with->status.error_message();
  with->close();
  auto health = grpc::health::v1::Health::NewStub(client->channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + milliseconds(5000));
  grpc::health::v1::HealthCheckResponse hr;
  EXPECT_TRUE(health->Check(&ctx, grpc::health::v1::HealthCheckRequest(), &hr).ok());
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

// Two servers on one port: gRPC sets SO_REUSEPORT by default, so the second one bound too and the
// kernel spread new connections between them (answers from either, alternately). The second must
// fail to bind and exit 1 naming the address; the first keeps answering.
TEST(IkServiceStartup, SecondServerOnTheSamePortFailsToBind) {
  auto first = startServer({}, "port_first");
  ASSERT_NE(first, nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  // `timeout` bounds the old behaviour, a second server that serves until killed.
  const CommandResult r = runCommand("timeout -k 5 20 " + kServerExe + " --port " + std::to_string(first->port()));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(first->address()), std::string::npos) << r.out;
  std::printf("second server on %s: exit %d after %.2f s: %s", first->address().c_str(), r.code, secs, r.out.c_str());
  // The first still answers, on a new connection each time.
  const Goal g = randomGoals(22, 1)[0];
  for (int i = 0; i < 6; ++i) {
    v1::SolveResponse resp;
    const grpc::Status st = clientFor(first->address())->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000));
    EXPECT_TRUE(st.ok()) << i << ": " << st.error_message();
  }
  ASSERT_TRUE(first->running()) << first->log();
  EXPECT_EQ(first->stop(milliseconds(10000)), 0) << first->log();
}

// --follow-training serving the shipped residual policy (v243104, the `fast` preset's lineage): a
// new learner's untrained first weights (v0) must not replace it; newer weights of the same lineage
// do; weights of another lineage (another preset) do not, whatever their version. Domain 38: no
// other test's (see the weights test above), since these weights would reach the actors of a test
// on the same domain.
TEST(IkServiceReload, FollowTrainingTakesOnlyNewerWeightsOfTheServedLineage) {
  const std::string residual_path = std::string(POISE_MODELS_DIR) + "/poise_fast_residual_policy.bin";
  auto shipped = loadPolicy(residual_path, test::defaultRobot()->fingerprint);
  ASSERT_TRUE(shipped.ok()) << shipped.status().message();
  const uint64_t v0 = shipped->meta().version;
  constexpr uint32_t kDomain = 38;
  auto server = startServer({"--policy", residual_path, "--follow-training", "--domain", std::to_string(kDomain)}, "lineage");
  ASSERT_NE(server, nullptr);
  auto participant = dds::Participant::create(kDomain);
  ASSERT_TRUE(participant.ok()) << participant.status().message();
  auto writer = dds::Writer::create<poise_wire_PolicyWeights>(**participant);
  ASSERT_TRUE(writer.ok()) << writer.status().message();
  ASSERT_TRUE((*writer)->waitForReaders(1, milliseconds(10000)).ok());
  auto c = clientFor(server->address());
  auto publish = [&](const Policy& p) {
    const std::vector<uint8_t> bytes = encodePolicy(p);
    poise_wire_PolicyWeights msg;
    wire::weightsToWire(bytes, p.meta(), p.meta().version, &msg);
    ASSERT_TRUE((*writer)->write(&msg).ok());
  };
  auto logHas = [&](const std::string& what) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (server->log().find(what) == std::string::npos && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(milliseconds(50));
    return server->log().find(what) != std::string::npos;
  };
  // A new learner's untrained weights: the same robot, layout and preset, version 0.
  publish(withVersion(*shipped, 0));
  EXPECT_TRUE(logHas("weights version 0 not taken")) << server->log();
  v1::GetModelInfoResponse info;
  ASSERT_TRUE(c->modelInfo(&info, milliseconds(5000)).ok());
  EXPECT_EQ(info.policy_version(), v0);
  EXPECT_EQ(info.policy_reloads(), 0u);
  // Another lineage (another preset, the same shapes) at a far higher version: not taken either.
  {
    PolicyMeta meta = shipped->meta();
    meta.preset = "paper_td3";
    meta.version = v0 + 100000;
    auto other = Policy::fromLayers(meta, shipped->layers());
    ASSERT_TRUE(other.ok()) << other.status().message();
    publish(*other);
    EXPECT_TRUE(logHas("weights version " + std::to_string(v0 + 100000) + " not taken")) << server->log();
    ASSERT_TRUE(c->modelInfo(&info, milliseconds(5000)).ok());
    EXPECT_EQ(info.policy_version(), v0);
  }
  // Newer weights of the served lineage are taken.
  publish(withVersion(*shipped, v0 + 200));
  EXPECT_TRUE(waitForInfo(*c, [&](const auto& i) { return i.policy_version() == v0 + 200 && i.policy_reloads() == 1; }, milliseconds(10000)))
      << server->log();
  const Goal g = randomGoals(23, 1)[0];
  v1::SolveResponse resp;
  EXPECT_TRUE(c->solve(requestFor(g.q0, g.goal, false), &resp, milliseconds(10000)).ok());
  EXPECT_EQ(resp.policy_version(), v0 + 200);
  EXPECT_EQ(server->stop(milliseconds(10000)), 0) << server->log();
}

}  // namespace
}  // namespace poise
