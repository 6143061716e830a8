// IkSolver: stable, precise inverse kinematics for one hand. Method (docs/ik_service.md, "The solver"):
//   1. optional: the learned policy's rollout (through the safety shield) while its steps are
//      safe, then braking to rest;
//   2. refinement: a static path of small QP steps (hand task, joint limits, the CoM projection
//      kept inside the support polygon with a margin via the CoM Jacobian, near capsule pairs kept
//      apart via their distance gradients), each point checked exactly; the path is then
//      time-scaled with accelerations chosen from the static margin (the dynamic ZMP moves about
//      z_com / g times the CoM acceleration) and ending at rest, and executed through the
//      environment; slower scalings, then smaller path margins, then detours through other
//      postures (restarts), if a step fails or the hand does not get there.
//   With a policy, two routes: refinement alone and policy + refinement (the second only when the
//   first misses; `policy_first` puts the policy's route first); the better answer is returned.
//
// Contract:
// - Every configuration in a returned trajectory was checked by the environment's physics
//   (common/environment.h: clip to the per-step bound, joint limits, dynamic ZMP over the control
//   period, capsules), and so was the stop (one zero step after the last configuration), whatever
//   the status: a step that would be unsafe is never returned.
// - Joint limits always hold (the environment clamps). Status: kReached (final error under the
//   tolerance), kNotReached (best safe configuration and its error), or an input error from
//   validate() naming the field.
// - Immutable after construction and thread-safe: solve() builds its own environment copies and
//   workspaces, so any number of threads may call it concurrently. It does not block; with
//   IkOptions::deadline set it stops planning at the deadline and returns what it has (safe),
//   marked IkSolution::stopped_at_deadline.
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "actor/policy.h"
#include "common/environment.h"

namespace poise {

struct IkOptions {
  double tolerance = 0.001;        // m
  int max_policy_steps = 150;
  int max_refine_steps = 1000;     // control periods the refinement may take (its time-scaled trajectory)
  bool use_policy = true;
  bool refine = true;
  bool return_trajectory = true;
  double stability_margin = 0.015; // m the planned path keeps the CoM projection inside the polygon (a third, then 0, if the goal needs the edge)
  double damping = 0.02;           // m, damping of the QP's hand task
  double gain = 1.0;               // fraction of the hand error (at most 5 cm) one path point aims to remove
  double max_velocity_change = 0.01;  // rad per period per joint: the acceleration limit (0.01 / 0.1 s^2 = 1 rad/s^2)
  double min_velocity_change = 0.0005;  // rad per period: the floor the time scaling's acceleration never goes under
  double balance_gain = 0.5;       // weight of the CoM-to-polygon-centre pull in the path objective
  double slow_margin = 0.05;       // m: kept for source compatibility; unused since the time scaling derives accelerations from the margin
  int patience = 10;               // path points (policy steps) without a new best error before the path (the policy stage) ends
  double max_path_step = 0.1;      // rad per joint between path points
  double collision_clearance = 0.002;  // m the path keeps between near capsules (the executed steps need > 0)
  int max_path_iterations = 150;   // path points at most
  int qp_iterations = 40;          // ADMM iterations per path point
  int restarts = 4;                // detours tried when no direct path reaches the tolerance (nominal pose, then random stable ones)
  bool policy_first = false;       // with a policy: refinement alone first, policy + refinement if that misses (true: the other order; slower on both goal sets)
  // Planning stops here (the best safe motion found so far is returned, kNotReached if short of
  // the tolerance); the time to execute that motion's check comes on top. Default: none.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  double policy_handover = 0.05;   // m: the policy stage ends once the hand is this close (the refinement is more precise)
  // The policy's actions pass through SafetyShield (actor/safety_shield.h, one-step, without the
  // stopping plan: the stage brakes and checks its rollout itself): a proposal that would tip the
  // ZMP over is scaled down instead of ending the policy stage.
  bool policy_shield = true;
};

enum class IkStatus { kReached, kNotReached };

struct IkSolution {
  IkStatus status = IkStatus::kNotReached;
  Eigen::VectorXd q_final;                 // actuated joints, action order
  std::vector<Eigen::VectorXd> trajectory; // start first, one entry per control period
  std::vector<Eigen::Vector3d> hand_path;
  std::vector<Eigen::Vector2d> zmp_path;
  double final_error = 0.0;                // m
  double min_stability_margin = 0.0;       // m over the trajectory (dynamic ZMP)
  double min_collision_distance = 0.0;     // m over the trajectory
  int policy_steps = 0, refine_steps = 0;  // control periods of each stage (the policy's include its braking to rest)
  uint64_t policy_version = 0;
  // IkOptions::deadline cut planning short: this is the best safe answer found by then (it may
  // still be kReached when the cut came after the tolerance was met).
  bool stopped_at_deadline = false;
};

class IkSolver {
 public:
  // `policies` maps hand names to their trained policies (a hand without one is refined from the
  // start). The policies must have been trained on `model` (fingerprint checked).
  static Result<std::unique_ptr<IkSolver>> create(RobotModelPtr model, EnvConfig env, std::vector<Policy> policies);

  // Checks a query: known hand, q_start size / finiteness / limits, goal finite and within the
  // robot's reach, tolerance in [1e-5, 0.1] m, step limits. Messages name the field.
  Status validate(const std::string& hand, const Eigen::VectorXd& q_start, const Eigen::Vector3d& p_W_goal,
                  const IkOptions& options) const;
  Result<IkSolution> solve(const std::string& hand, const Eigen::VectorXd& q_start, const Eigen::Vector3d& p_W_goal,
                           const IkOptions& options) const;

  const RobotModel& model() const { return *model_; }
  const Policy* policyFor(const std::string& hand) const;
  double reachRadius() const { return reach_radius_; }

 private:
  IkSolver(RobotModelPtr model, EnvConfig env, std::vector<Policy> policies);
  RobotModelPtr model_;
  EnvConfig env_;
  std::vector<Policy> policies_;
  double reach_radius_ = 0.0;  // bound on |goal| from the base frame origin, from the kinematic chain
};

}  // namespace poise
