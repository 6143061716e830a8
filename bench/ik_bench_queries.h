// The IK service benchmarks' queries and figures: reachable goals sampled from the robot's
// workspace as the environment's episodes start (ReachEnv::reset(): a random stable,
// collision-free start and a goal the hand can reach), the SolveRequest for one, and latency
// percentiles.
//
// Contract:
// - sampleGoals(model, seed, n, hand): n goals (fewer only if a reset fails), the same for the same seed.
// - sampleHardGoals() (bench/hard_goals.h): the hard set.
// - requestFor(goal, trajectory, hand): that hand (right by default), the goal's start in action order, tolerance 1 mm.
// - latencyStats(): mean, p50, p99 and max of the samples (nearest rank); zeros when empty.
// - processCpuSeconds(pid): user + system CPU seconds from /proc/PID/stat; < 0 when unreadable.
// - No state; thread-safe.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "bench/hard_goals.h"
#include "common/environment.h"
#include "proto/ik_service.pb.h"

namespace poise::bench {


inline std::vector<IkGoal> sampleGoals(const RobotModelPtr& model, uint64_t seed, int n, const std::string& hand = "right") {
  EnvConfig c;
  c.seed = seed;
  c.hand = hand;
  ReachEnv env(model, c);
  std::vector<IkGoal> goals;
  for (int i = 0; i < n && env.reset().ok(); ++i) goals.push_back({env.q(), env.goal(), {}, ""});
  return goals;
}

inline poise::ik::v1::SolveRequest requestFor(const IkGoal& g, bool trajectory, const std::string& hand = "right") {
  poise::ik::v1::SolveRequest r;
  r.set_hand(hand);
  for (int a = 0; a < g.q0.size(); ++a) r.mutable_start()->add_positions(g.q0[a]);
  r.mutable_goal()->set_x(g.goal.x());
  r.mutable_goal()->set_y(g.goal.y());
  r.mutable_goal()->set_z(g.goal.z());
  r.set_tolerance(0.001);
  r.set_return_trajectory(trajectory);
  return r;
}

struct LatencyStats {
  double mean = 0, p50 = 0, p99 = 0, max = 0;
};

inline LatencyStats latencyStats(std::vector<double> v) {
  LatencyStats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  auto q = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size() - 1) + 0.5))]; };
  s.p50 = q(0.5);
  s.p99 = q(0.99);
  s.max = v.back();
  return s;
}

inline double processCpuSeconds(pid_t pid) {
  FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/stat").c_str(), "r");
  if (!f) return -1.0;
  char buf[1024];
  const size_t n = std::fread(buf, 1, sizeof(buf) - 1, f);
  std::fclose(f);
  buf[n] = '\0';
  const char* p = std::strrchr(buf, ')');  // the command name may hold spaces
  if (!p) return -1.0;
  unsigned long long utime = 0, stime = 0;
  // After ") ": state ppid pgrp session tty_nr tpgid flags minflt cminflt majflt cmajflt utime stime
  if (std::sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %llu %llu", &utime, &stime) != 2) return -1.0;
  return static_cast<double>(utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// The robot a benchmark runs: --robot CFG (the default robot), --policy FILE|none (the shipped
// warm start for the default robot, none for another: a policy only serves the robot it was
// trained on), --hand H (right). take() consumes one flag; serverArgs() is what poise-ik-server
// needs to serve the same.
struct BenchRobot {
  std::string robot_path = defaultRobotConfigPath();
  std::string policy_path;  // resolved by policy()
  std::string hand = "right";
  bool take(const std::string& flag, int& i, int argc, char** argv) {
    if (i + 1 >= argc) return false;
    if (flag == "--robot") robot_path = argv[++i];
    else if (flag == "--policy") policy_path = argv[++i];
    else if (flag == "--hand") hand = argv[++i];
    else return false;
    return true;
  }
  std::string policy() const {
    if (!policy_path.empty()) return policy_path;
    return robot_path == defaultRobotConfigPath() ? modelsDir() + "/poise_fast_policy.bin" : "none";
  }
  std::vector<std::string> serverArgs() const { return {"--robot", robot_path, "--policy", policy()}; }
  static constexpr const char* kUsage = "[--robot CFG] [--policy FILE|none] [--hand H]";
};

}  // namespace poise::bench
