// RobotInit: a draft robot config (docs/robot_config.md) from a URDF alone, every guess commented,
// for `poise robot init --urdf FILE --out CFG`; the user reads it, edits it and runs
// `poise robot check` (common/robot_check.h).
//
// Contract:
// - draftRobotConfig() parses the URDF (urdfdom) and guesses, at q = 0 in the root frame (URDFs
//   are z-up):
//   - the feet: the two lowest leaf links of chains with at least three movable joints below the
//     root, left = larger y; each sole at the foot's lowest collision primitive (box, sphere or
//     cylinder) when the URDF has them, else 3 cm below the foot link's origin; sole size from
//     those primitives, else 0.12 x 0.06 m; `up` the root's z and `forward` its x, in the foot
//     link's frame;
//   - the arms: the two other leaf chains with at least two movable joints whose leaves lie
//     farthest from the root's x-z plane (left = larger y); the hand link is the chain's last
//     link, its tip the link origin (to measure with `poise robot frames`);
//   - the action: the movable joints from the root to the arms' common ancestor (a waist, if
//     any) and each arm's joints; the legs and any other chain (a head) stay in `stance` at 0,
//     clamped into their limits;
//   - capsules: one per link on the legs, the arms and the path between them: from the link's
//     origin to its child joint, radius from a collision primitive, else a quarter of the
//     segment's length (1.5-8 cm);
//   - ignore_pairs: the capsule pairs that overlap at q = 0 and that no joint between them moves
//     apart, as `check` would report them.
// - Returns the YAML text (its `urdf:` path as given), or a Status naming the URDF and what could
//   not be found (no two legs, no two arms). No other I/O than reading the URDF.
#pragma once

#include <string>

#include "common/status.h"

namespace poise {

struct RobotInitOptions {
  std::string urdf_path;        // read from here
  std::string urdf_in_config;   // what the draft's `urdf:` says (relative to the config, or absolute)
  std::string name;             // the draft's `name:`; empty: the URDF's robot name
};

Result<std::string> draftRobotConfig(const RobotInitOptions& options);

}  // namespace poise
