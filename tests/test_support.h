// Helpers shared by the tests: the shipped robots, the Poppy model among them (models/robots/;
// a test that needs it fails when it is missing).
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "common/robot_model.h"
#include "common/rng.h"

namespace poise::test {

inline std::string defaultRobotPath() { return std::string(POISE_MODELS_DIR) + "/poise_humanoid.yaml"; }
inline std::string poppyConfigPath() { return std::string(POISE_MODELS_DIR) + "/poppy_humanoid.yaml"; }
inline std::string poppyUrdfPath() { return std::string(POISE_MODELS_DIR) + "/robots/poppy_humanoid/poppy_humanoid.urdf"; }
inline bool havePoppy() { return std::filesystem::exists(poppyUrdfPath()); }

inline RobotModelPtr loadOrDie(const std::string& path) {
  auto r = loadRobotModel(path);
  if (!r.ok()) {
    ADD_FAILURE() << r.status().message();
    return nullptr;
  }
  return *r;
}

inline RobotModelPtr defaultRobot() {
  static RobotModelPtr m = loadOrDie(defaultRobotPath());
  return m;
}

inline RobotModelPtr poppyRobot() {
  static RobotModelPtr m = havePoppy() ? loadOrDie(poppyConfigPath()) : nullptr;
  return m;
}

#define POISE_REQUIRE_POPPY() \
  if (!::poise::test::havePoppy()) FAIL() << "no " << ::poise::test::poppyUrdfPath() << " (shipped in models/robots/)"

// Uniformly random actuated configuration inside the limits, as a full configuration.
inline Eigen::VectorXd randomConfiguration(const RobotModel& m, Rng& rng) {
  Eigen::VectorXd q = m.q_nominal;
  for (int q_index : m.actuated) q[q_index] = rng.uniform(m.joints[q_index].lower, m.joints[q_index].upper);
  return q;
}

}  // namespace poise::test
