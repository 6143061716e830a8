// IK proto conversion: the one place that converts between poise.ik.v1 messages
// (proto/ik_service.proto) and the solver's types (ik/ik_solver.h), and validates every
// incoming query before it reaches the solver.
//
// Contract:
// - queryFromProto() checks what the wire can get wrong (missing goal or hand, NaN / infinite
//   values, vector lengths, unknown or repeated joint names, start outside the joint limits,
//   tolerance and step limits out of range), then IkSolver::validate() for the rest (the goal
//   within the hand's reach, ...). A failure is an invalidArgument Status whose message starts with
//   the field, prefixed by `prefix` for batch entries: "queries[3].goal.x is NaN",
//   "start.positions has 12 values, expected 13", "hand \"lfet\" unknown (known: left, right)",
//   "tolerance 0 must be in [1e-05, 0.1] m". Strings from the request are quoted and cut to 64
//   characters in messages.
// - checkBatchSize(): "batch has 5000 queries, max 1024".
// - solutionToProto() / modelInfoToProto() fill a response from the solver's outputs (no
//   validation needed: they come from the solver).
// - toGrpcStatus(): Poise StatusCode -> grpc::StatusCode, message unchanged.
// - No state; thread-safe.
#pragma once

#include <grpcpp/support/status.h>

#include <Eigen/Core>
#include <string>

#include "common/status.h"
#include "ik/ik_solver.h"
#include "proto/ik_service.pb.h"

namespace poise::ikrpc {

inline constexpr int kDefaultMaxBatch = 1024;
inline constexpr double kMinTolerance = 1e-5;  // m, as IkSolver::validate
inline constexpr double kMaxTolerance = 0.1;   // m
inline constexpr int kMaxStageSteps = 10000;

// A validated query in the solver's types.
struct IkQuery {
  std::string hand;
  Eigen::VectorXd q_start;    // actuated joints, action order
  Eigen::Vector3d p_W_goal = Eigen::Vector3d::Zero();
  IkOptions options;
};

Result<IkQuery> queryFromProto(const poise::ik::v1::SolveRequest& request, const IkSolver& solver, const std::string& prefix = "");
Status checkBatchSize(const poise::ik::v1::SolveBatchRequest& request, int max_batch);

// `hand` is the query's end effector (for hand_final). solve_time_ms is the solver's wall time.
void solutionToProto(const IkSolution& solution, const IkSolver& solver, const IkQuery& query, double solve_time_ms,
                     poise::ik::v1::SolveResponse* out);

// What the server knows about the policy it serves, next to the solver.
struct ServedPolicy {
  bool present = false;
  PolicyMeta meta;
  uint64_t wire_fingerprint = 0;  // wire::wireFingerprintOf(meta)
  uint64_t checksum = 0;          // FNV-1a of encodePolicy()
  std::string source;             // file path or "dds"
};

void modelInfoToProto(const IkSolver& solver, const EnvConfig& env, const ServedPolicy& policy, int max_batch,
                      uint64_t reloads, poise::ik::v1::GetModelInfoResponse* out);

// Reach radius of one end effector as IkSolver::validate measures it (chain length from the root).
double handReach(const RobotModel& model, int ee);

grpc::Status toGrpcStatus(const Status& status);

}  // namespace poise::ikrpc
