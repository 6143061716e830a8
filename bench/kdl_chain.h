// KdlArmChain: the robot model's chain from the base frame W to one hand's tip as a KDL::Chain,
// for the classical IK baseline in bench_ik (KDL's ChainIkSolverPos_LMA). Bench-only: the core
// libraries never depend on KDL.
//
// Contract: built once from a RobotModel and an end effector; the chain holds only the actuated
// joints on the path from the root to the hand (for the default robot's right hand: the 5 torso
// joints and the 4 right-arm joints, 9 of the 13); the legs are fixed at the stance (W -> root is one
// fixed segment) and every other joint keeps the value given to solve(). Not thread-safe (the LMA
// solver keeps its own scratch): one per thread.
#pragma once

#include <Eigen/Core>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <memory>
#include <vector>

#include "common/robot_model.h"

namespace poise::bench {

class KdlArmChain {
 public:
  KdlArmChain(const RobotModel& model, int end_effector);

  // Position-only IK (orientation weight 0) from q_start (actuated, action order). Writes the
  // answer (actuated, action order; joints off the chain unchanged) and returns KDL's error code.
  int solve(const Eigen::VectorXd& q_start, const Eigen::Vector3d& p_W_goal, Eigen::VectorXd* q_out);
  // Hand tip in W by KDL's own forward kinematics (to check the chain against ours).
  Eigen::Vector3d handPosition(const Eigen::VectorXd& q_act);

  const KDL::Chain& chain() const { return chain_; }
  const std::vector<int>& chainJoints() const { return action_index_; }  // action index per KDL joint

 private:
  KDL::Chain chain_;
  std::vector<int> action_index_;
  std::unique_ptr<KDL::ChainIkSolverPos_LMA> lma_;  // keeps a reference to chain_
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk_;
};

}  // namespace poise::bench
