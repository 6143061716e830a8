// urdfdom's pose as Poise's Pose (common/robot_model.h): the one converter, shared by the robot
// loader (robot_model.cpp) and the draft-config writer (robot_init.cpp). Header-only, no state.
#pragma once

#include <urdf_model/pose.h>

#include <Eigen/Geometry>

#include "common/robot_model.h"

namespace poise {

inline Pose toPose(const urdf::Pose& u) {
  Pose X;
  double qx, qy, qz, qw;
  u.rotation.getQuaternion(qx, qy, qz, qw);
  X.R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
  X.p = {u.position.x, u.position.y, u.position.z};
  return X;
}

}  // namespace poise
