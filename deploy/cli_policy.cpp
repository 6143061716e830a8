// `poise policy migrate`: rewrites a policy made when robot fingerprints hashed the config and URDF
// text (RobotModel::legacy_fingerprint) with the robot's semantic fingerprint, after checking that
// it was made for exactly these files; and a policy whose notes predate naming the robot gets
// "robot <name>; " in front of them, so a mismatch error names the robot it was made for. The
// weights are never touched. Eigen only (no LibTorch).
#include <cstdio>

#include "actor/policy.h"
#include "common/cli_flags.h"
#include "common/robot_model.h"

namespace poise::cli {

int policyCommand(int argc, char** argv) {
  if (argc < 3 || std::string(argv[2]) != "migrate")
    return fail("policy", invalidArgument("expected `poise policy migrate --policy FILE [--robot CFG] [--out FILE]`"));
  Flags flags({"--policy", "--robot", "--out"}, {}, {});
  if (Status st = flags.parse(argc, argv, 3); !st.ok()) return fail("policy migrate", st);
  if (!flags.has("--policy")) return fail("policy migrate", invalidArgument("--policy: required"));
  const std::string path = flags.get("--policy"), out = flags.get("--out", path);
  auto model = loadRobotModel(flags.get("--robot", defaultRobotConfigPath()));
  if (!model.ok()) return fail("policy migrate", model.status().withContext("--robot"));
  const RobotModel& m = **model;
  auto policy = loadPolicy(path);  // no fingerprint check yet: it is what is examined
  if (!policy.ok()) return fail("policy migrate", policy.status().withContext("--policy"));
  const uint64_t had = policy->meta().robot_fingerprint;
  const bool names_robot = policy->meta().notes.rfind("robot ", 0) == 0;
  if (had == m.fingerprint && names_robot) {
    std::printf("%s: already carries the robot's fingerprint %s and names it in its notes\n", path.c_str(), fingerprintHex(had).c_str());
    return kExitOk;
  }
  if (had != m.fingerprint && had != m.legacy_fingerprint)
    return fail("policy migrate", invalidArgument("--policy " + path + ": robot_fingerprint " + fingerprintHex(had) +
                                                  " is neither the robot's (" + fingerprintHex(m.fingerprint) +
                                                  ") nor the text fingerprint of its files (" + fingerprintHex(m.legacy_fingerprint) +
                                                  "): it was made for another robot or other files, and migrating would lie"));
  PolicyMeta meta = policy->meta();
  meta.robot_fingerprint = m.fingerprint;
  if (!names_robot) meta.notes = "robot " + m.name + "; " + meta.notes;
  auto migrated = Policy::fromLayers(meta, policy->layers());
  if (!migrated.ok()) return fail("policy migrate", migrated.status());
  if (Status st = savePolicy(*migrated, out); !st.ok()) return fail("policy migrate", st.withContext("--out"));
  std::printf("%s: robot_fingerprint %s -> %s (robot '%s'; notes: %s), written to %s\n", path.c_str(), fingerprintHex(had).c_str(),
              fingerprintHex(m.fingerprint).c_str(), m.name.c_str(), meta.notes.c_str(), out.c_str());
  return kExitOk;
}

}  // namespace poise::cli
