// ReachEnv: the paper's Algorithm 1 (humanoid reaching environment) with the reward of Eq. (4).
//
// Episode: reset() samples a start configuration of the actuated joints that is statically stable
// (CoM over the support polygon with `stability_margin`) and collision-free, and a goal that is the
// hand position of another such configuration (so it is reachable). step(a): clip a to
// +-action_bound (rad per control period), q += a, clamp to the joint limits, FK, dynamic ZMP
// (zmp.h, finite differences over control_period), self-collision, reward:
//   r = -alpha * dist_cm - beta * ||dq||   when stable and collision-free, where dq is
//       q - q_start (env.motion: start) or q - q_prev (env.motion: step),
//   r = -kappa                             otherwise,
//   r += lambda and done when dist < reach_threshold (and the step is stable and collision-free).
// The episode is truncated after max_steps.
//
// State layout (size stateSize()), n = numActuated:
//   paper:    [q (n), p_W_hand (3), p_W_goal (3), done (1)]                         = n + 7
//   extended: paper + [p_W_goal - p_W_hand (3), zmp_W (2), margin (1),
//                      q - q_start (n), q - q_prev (n),
//                      J_W_hand^T (p_W_goal - p_W_hand) (n), J_W_hand (3n, row-major)] = 7n + 13
//   guarded:  extended + the four groups below                                       = 13n + 18
//     precision (from 7n + 13): [u = e / (|e| + 1 cm) (3), log((|e| + 1 mm) / 1 cm) (1),
//                                J_W_hand^T u (n)], e = p_W_goal - p_W_hand
//     guidance (from 8n + 17):  [room_up (n), room_down (n), dq_dls (n)]
//             room = distance to the upper / lower joint limit over 0.2 rad, clipped to [0, 1];
//             dq_dls = W J^T (J W J^T + (0.1 m)^2 I)^-1 u, the damped least-squares joint step
//             towards the goal, with W the room in the direction a first, unweighted pass moves
//             each joint (so joints run down against a limit stop pulling the solution); a joint
//             the weighted pass reverses is scaled by its room in the new direction.
//     balance (from 11n + 17):  [dq_balance (n)]
//             dq_balance = N J_c^T (J_c J_c^T + (1 cm)^2 I)^-1 dc, the joint step that moves the
//             static CoM c (xy) by dc = 0.5 (2 cm - margin_c) towards the support polygon's
//             centre when its margin margin_c is under 2 cm (zero otherwise), projected by
//             N = I - J^T (J J^T + (1 cm)^2 I)^-1 J into the hand task's null space: balance
//             through the 10 redundant joints without moving the hand (to first order).
//     collision (from 12n + 17): [g_collision (n), lo_collision (1)]
//             for the nearest pair of capsules the actuated joints move (dynamic pairs) whose
//             surface distance d is under 3 cm: g_collision = d d / d q = (p_a - p_b)^T (J_a - J_b)
//             / |p_a - p_b| at the closest points, and lo_collision = -0.3 (d - 1 cm), a velocity
//             damper: a step a with g_collision . a >= lo_collision closes at most 30% of the gap
//             above 1 cm per step (and backs off below it); both zero with no pair that near.
//   The classical yardsticks (actor/dls_baseline.h) read the guarded layout: dls uses the
//   guidance step, dls-balanced adds the balance step, dls-guarded also the collision damper.
// The Jacobian terms give the critic the local map from joint steps to hand motion, which it
// otherwise has to learn from data (the action moves the hand by J a, centimetres at most).
// The precision terms keep the direction to the goal and its distance readable near the goal: the
// normalised extended terms shrink with the error, so at 1 cm they are ~1/30 of their spread and
// the policy cannot tell 0.8 cm from 1.5 cm (where the shipped policy dithers).
// The guidance terms hand the policy the classical IK step: J^T u is a gradient that stalls against
// joint limits, and a greedy limit-weighted DLS controller reaches 293 of the 300 held-out goals
// (ignoring safety) where the (retired) precise-layout policy reached ~80%; what is left to learn is the speed
// profile that keeps the ZMP inside and the detours around collisions (docs/research/12_guided_state.md).
// The balance term fixes the classical step's main failure: half of its unsafe trials end at
// the goal in a pose whose CoM is outside the support polygon (docs/research/13_balanced_yardstick.md, finding 9).
// The collision terms address what is left after it: the forearm pressed against the torso on its way
// to the goal, where the shield can only hold (docs/research/15_guarded_yardstick.md, finding 11).
// One environment per thread; deterministic for a given seed.
#pragma once

#include <Eigen/Core>
#include <string>

#include "common/config.h"
#include "common/kinematics.h"
#include "common/rng.h"
#include "common/self_collision.h"
#include "common/support_polygon.h"
#include "common/zmp.h"

namespace poise {

struct EnvConfig {
  std::string hand = "right";     // end effector the goal refers to
  std::string state = "extended"; // "paper", "extended" or "guarded" (layouts above)
  int max_steps = 150;
  double action_bound = 0.05;     // rad per control period
  double control_period = 0.1;    // s, for the dynamic ZMP
  double alpha = 1.0 / 70.0;      // per cm of hand distance
  double beta = 10.0 / (2.0 * 3.14159265358979323846);  // per rad of the motion term
  // Eq. (4)'s motion term sqrt(sum dq_i^2): "start" reads dq as q - q_start (the episode's start
  // configuration), "step" as q - q_prev (this step's joint motion, the q-dot the paper says it
  // minimises; Markov in the paper's own state, which does not hold q_start).
  std::string motion = "start";
  double kappa = 20.0;            // penalty for an unstable or colliding step
  double lambda = 10.0;           // bonus for reaching the goal
  // "replace" (paper Eq. 4: an unsafe step earns -kappa only) or "add" (-kappa on top of the
  // distance and motion terms, so the distance gradient survives unsafe steps).
  std::string unsafe_penalty = "replace";
  // A graded balance term (0 = off, the paper): -zmp_margin_penalty * clamp((zone - margin) /
  // zone, 0, 1) on every step, margin being the dynamic ZMP's signed distance to the support
  // polygon's edge. kappa alone is a cliff in action space that the critic smooths over, and a
  // policy sitting just before it falls over on the first step from rest; this gives the critic
  // a slope towards the edge (docs/research/28_critic_stability.md).
  double zmp_margin_penalty = 0.0;
  double zmp_margin_zone = 0.02;  // m
  double reach_threshold = 0.01;  // m
  double stability_margin = 0.0;  // m the ZMP must stay inside the support polygon
  double collision_clearance = 0.0;  // m between capsules
  double goal_joint_radius = 0.0; // > 0: the goal configuration lies within +-radius (rad) of the start per joint (a curriculum / tiny task)
  int reset_attempts = 10000;     // samples tried per reset before giving up
  uint64_t seed = 1;

  void bind(ConfigBinder& b, const std::string& prefix = "env.");
  Status validate() const;
};

struct StepResult {
  double reward = 0.0;
  bool done = false;              // goal reached (terminal)
  bool truncated = false;         // step limit reached without the goal
  bool stable = true;
  bool collision_free = true;
  double distance = 0.0;          // m, hand to goal after the step
  double margin = 0.0;            // m, signed ZMP distance to the support polygon edge
  Eigen::Vector2d zmp_W = Eigen::Vector2d::Zero();
};

class ReachEnv {
 public:
  // The config must validate(); the hand must exist. Use create() at boundaries.
  ReachEnv(RobotModelPtr model, const EnvConfig& config);
  static Result<ReachEnv> create(RobotModelPtr model, const EnvConfig& config);

  // Samples a start and a goal; returns the state. Status is an error only when no stable,
  // collision-free configuration was found in reset_attempts samples.
  Status reset();
  // Starts from a given actuated configuration (at rest) towards a given goal.
  Status resetTo(const Eigen::VectorXd& q_start, const Eigen::Vector3d& p_W_goal);
  StepResult step(const Eigen::Ref<const Eigen::VectorXd>& action);

  const Eigen::VectorXd& state() const { return state_; }
  int stateSize() const { return state_size_; }
  int actionSize() const { return model_->numActuated(); }
  double actionBound() const { return config_.action_bound; }
  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::VectorXd& qStart() const { return q_start_; }
  const Eigen::Vector3d& goal() const { return p_W_goal_; }
  Eigen::Vector3d handPosition() const { return endEffectorPosition(*model_, data_, hand_); }
  int steps() const { return steps_; }
  const Eigen::Vector2d& zmp() const { return zmp_W_; }  // of the last step (static after a reset)
  double margin() const { return margin_; }
  const RobotModel& model() const { return *model_; }
  const RobotModelPtr& modelPtr() const { return model_; }
  const EnvConfig& config() const { return config_; }
  const SupportPolygon& supportPolygon() const { return polygon_; }
  int hand() const { return hand_; }
  Rng& rng() { return rng_; }

  // Draws a uniformly random actuated configuration that is statically stable and collision-free.
  Status sampleRestingConfiguration(Eigen::VectorXd* q_act);
  // Static checks of one actuated configuration (leaves data_ at q; call reset after).
  bool isRestingStable(const Eigen::VectorXd& q_act);

  static int stateSizeFor(const std::string& layout, int num_actuated);
  // Layouts carrying goal - hand, q - q_start, q - q_prev and J (so hindsight can relabel them).
  static bool layoutHasGoalTerms(const std::string& layout);
  // Ok when relabelGoal() can recompute this config's reward from a stored state; else an error
  // naming replay.her_fraction (the trainer and the replay server check it alike).
  static Status checkRelabeling(const EnvConfig& config);
  static constexpr double kPrecisionScale = 0.01;  // m: the distance below which the precision terms shrink
  static constexpr double kLimitZone = 0.2;        // rad: guidance terms, room to a joint limit saturates here
  static constexpr double kDlsDamping = 0.1;       // m: guidance terms, damping of the least-squares step
  static constexpr double kBalanceZone = 0.02;     // m: balance term, CoM margin under which the balance step acts
  static constexpr double kBalanceGain = 0.5;      // balance term: CoM step per metre of margin missing
  static constexpr double kBalanceDamping = 0.01;  // m: balance term, damping of both least-squares solves
  static constexpr double kCollisionZone = 0.03;    // m: guarded layout, capsule distance under which the damper acts
  static constexpr double kCollisionTarget = 0.01;  // m: guarded layout, the distance the damper keeps
  static constexpr double kCollisionDamper = 0.3;   // guarded layout: fraction of the gap above the target closed per step
  // The feasible range of one step's reward and of a discounted return, from the config and the
  // robot alone. step_min: the farthest the hand can be from any goal (twice the length of the
  // hand's chain from its topmost actuated joint) and the largest motion term (the actuated
  // joints' ranges for motion "start", the action box for "step"), plus kappa. step_max: the
  // reach bonus (every shaped term is <= 0). Only a reach is terminal, so a return lies in
  // [step_min / (1 - gamma), step_max]: a TD target outside it is the critic extrapolating.
  struct ValueRange {
    double step_min = 0.0, step_max = 0.0, q_min = 0.0, q_max = 0.0;
  };
  static ValueRange valueRange(const RobotModel& model, const EnvConfig& config, int hand, double gamma);
  // Eq. (4) without the reach bonus: distance in m, motion = ||q - q_start|| or ||q - q_prev|| (env.motion).
  static double rewardOf(const EnvConfig& config, bool safe, double distance, double motion);
  // The graded balance term above (>= 0, subtracted from the reward); 0 when the option is off.
  static double marginPenaltyOf(const EnvConfig& config, double margin);

  // Hindsight relabeling of one stored transition (layouts with goal terms): writes `goal` into the
  // goal entries of state and next_state and recomputes reward and terminal as step() would have.
  // `safe` is whether the step was stable and collision-free.
  static void relabelGoal(const EnvConfig& config, int num_actuated, float* state, float* next_state, float* reward,
                          float* terminal, const float* goal, bool safe);
  // Offsets into the state vector (all layouts): where the hand and the goal are.
  static int handOffset(int num_actuated) { return num_actuated; }
  static int goalOffset(int num_actuated) { return num_actuated + 3; }
  // Guarded layout: where dq_dls starts (num_actuated values).
  static int guidedStepOffset(int num_actuated) { return 10 * num_actuated + 17; }
  // Guarded layout: where dq_balance starts (num_actuated values).
  static int balanceStepOffset(int num_actuated) { return 11 * num_actuated + 17; }
  // Guarded layout: where g_collision starts (num_actuated values, then lo_collision).
  static int collisionOffset(int num_actuated) { return 12 * num_actuated + 17; }

 private:
  void computeState(bool done);
  template <typename T>
  static void writePrecisionTerms(int num_actuated, T* state);  // from the extended terms already in state
  template <typename T>
  static void writeGuidanceTerms(int num_actuated, T* state);   // dq_dls from J, u and the room already in state
  void loadConfiguration(const Eigen::VectorXd& q_act);
  void writeBalanceTerms();  // dq_balance from the CoM in data_ and J_W_hand_
  void writeCollisionTerms();  // g_collision and lo_collision from the capsules in data_

  RobotModelPtr model_;
  EnvConfig config_;
  int hand_ = 0;
  bool extended_ = true;
  bool guarded_ = false;
  bool motion_per_step_ = false;  // env.motion == "step"
  Eigen::Vector2d polygon_centre_W_ = Eigen::Vector2d::Zero();  // mean of the support polygon's vertices
  Eigen::MatrixXd J_W_com_, J_W_a_, J_W_b_;  // CoM and collision point Jacobians (scratch)
  CollisionDistance nearest_;   // guarded layout: the nearest dynamic pair step() found for this configuration
  bool nearest_valid_ = false;
  int state_size_ = 0;
  KinematicsData data_;
  ZmpEstimator zmp_;
  SupportPolygon polygon_;
  Rng rng_;
  Eigen::VectorXd q_full_, q_, q_start_, q_prev_, lower_, upper_, state_;
  Eigen::Vector3d p_W_goal_ = Eigen::Vector3d::Zero();
  Eigen::Vector2d zmp_W_ = Eigen::Vector2d::Zero();
  Eigen::MatrixXd J_W_hand_;
  double margin_ = 0.0;
  int steps_ = 0;
};

}  // namespace poise
