// IkSolver: stable, precise inverse kinematics for one hand: the learned policy's rollout, then a
// damped-least-squares refinement that keeps every configuration stable (dynamic ZMP inside the
// support polygon with a margin) and collision-free, stopping at the requested tolerance.
//
// Contract:
// - Every configuration in a returned trajectory was checked by the environment's physics
//   (common/environment.h: clip to the per-step bound, joint limits, dynamic ZMP over the control
//   period, capsules), including the final stop (one zero step). A step that would be unsafe is
//   never taken: the policy stage ends before it, the refinement shortens or drops it.
// - Joint limits always hold (the environment clamps). Status: kReached (final error under the
//   tolerance), kNotReached (best safe configuration and its error), or an input error from
//   validate() naming the field.
// - Immutable after construction and thread-safe: solve() builds its own environment copy and
//   workspaces, so any number of threads may call it concurrently.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "actor/policy.h"
#include "common/environment.h"

namespace poise {

struct IkOptions {
  double tolerance = 0.001;        // m
  int max_policy_steps = 150;
  int max_refine_steps = 300;
  bool use_policy = true;
  bool refine = true;
  bool return_trajectory = true;
  double stability_margin = 0.005; // m the ZMP keeps from the polygon edge during refinement
  double damping = 0.02;           // m, DLS damping (lambda)
  double gain = 0.5;               // fraction of the DLS correction taken per step (geometric convergence, so the robot decelerates)
  double max_velocity_change = 0.01;  // rad per step per joint: the acceleration limit (0.01 / 0.1 s^2 = 1 rad/s^2)
  double balance_gain = 0.5;       // weight of the CoM-to-polygon-centre task next to the hand task (grows near the edge)
  double slow_margin = 0.05;       // m: below this ZMP margin the speed cap shrinks in proportion (to 20% at 0)
  int patience = 30;               // refinement steps without a new best error before giving up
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
  int policy_steps = 0, refine_steps = 0;
  uint64_t policy_version = 0;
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
