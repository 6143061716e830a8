// RobotCheck: the misconfigurations of a robot config that load without error but make training
// or serving fail, or quietly wrong (`poise robot check`, docs/robot_config.md "Checking a config").
//
// Contract:
// - checkRobot() reads a loaded model (load it with RobotLoadOptions::allow_static_overlaps so the
//   pairs that always overlap are reported, all of them, instead of failing the load on the first)
//   and returns every problem found, each naming the config field (or URDF element) to change and
//   a suggested value or action. An empty list means clean. Deterministic for a seed.
// - Checks: capsule pairs that overlap in every sampled configuration (uniform over the actuated
//   joints' limits, the rest at the stance) and at the nominal pose; the soles (the centre of mass
//   above the sole plane, the base sole level with the URDF root's z axis, the second sole
//   coplanar with and at the height of the first); the nominal pose statically stable (CoM over
//   the support polygon); link inertias (positive, triangle inequality, principal moments no
//   larger than mass x extent^2 allows); actuated joints that are mimic followers or continuous;
//   actuated joint ranges that are empty or wider than a full turn, or one range shared by every
//   actuated joint (a URDF placeholder).
// - No I/O; thread-safe (the model is immutable; the check keeps its own workspace).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/robot_model.h"

namespace poise {

struct RobotProblem {
  std::string check;       // "collision.always", "feet.up", "feet.coplanar", "stability.nominal", "inertia", "actuated", "limits", "limits.placeholder"
  std::string field;       // what to change: "collision.ignore_pairs", "feet.left.up", "urdf: link 'x' <inertia>", ...
  std::string message;     // what is wrong, with the measured values
  std::string suggestion;  // a value or an action
};

struct RobotCheckOptions {
  int samples = 2000;      // configurations sampled for the collision pass
  uint64_t seed = 1;
};

std::vector<RobotProblem> checkRobot(const RobotModel& model, const RobotCheckOptions& options = {});

}  // namespace poise
