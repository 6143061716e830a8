// ViewJson: the one converter between the web view's JSON (deploy/view/view.js) and the robot
// model and IK service messages, for `poise view` (deploy/view_server.h) and `poise report`.
//
// Contract:
// - modelJson(): everything the page draws the robot from, in W (centre of the base sole, z up):
//   every link with its URDF name, the pose of the URDF root in W (constant in double support),
//   capsules in their link frames, hands (link and tip), soles, the support polygon, the movable
//   joints with limits and the nominal full configuration, and the served model info (with, per
//   hand, whether a policy is served for it).
// - solveRequestFromJson(): the page's query {hand, goal: [x, y, z], tolerance?, route?} to a
//   SolveRequest that always returns the trajectory; a bad field gives invalidArgument naming it
//   ("goal[1] is not a finite number"). route "service" (default: the server's own order) or
//   "policy" (the policy's route only: policy first, no refinement); route must be a string.
// - checkRouteServed(): route "policy" needs a policy for the hand on the server (GetModelInfo's
//   has_policy); else invalidArgument naming route and why (no policy, or it drives another hand).
// - seedFromQuery(): the /api/goal seed, decimal digits only, within uint64 ("-1", "+1", " 1" and
//   2^64 are invalidArgument naming seed).
// - answerJson(): a SolveResponse as the page animates it. For every trajectory entry: the full
//   configuration by joint name, the hand and dynamic ZMP the server reported, the ZMP's signed
//   distance to the support polygon edge (margin, m, > 0 inside) and the smallest capsule distance,
//   both recomputed here from the model. Fails (invalidArgument) when the answer's sizes do not
//   match the model, e.g. a server that serves another robot.
// - episodeJson(): a policy's episode (actor/evaluation.h rolloutPolicy) in the same form as
//   answerJson, so the page and the report draw both alike (status REACHED when the episode
//   reached its tolerance with every step safe; "safe" per step).
// - Pure functions; thread-compatible (each call builds its own workspace).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "actor/evaluation.h"
#include "common/robot_model.h"
#include "common/status.h"
#include "proto/ik_service.pb.h"

namespace poise::view {

nlohmann::json modelJson(const RobotModel& model, const poise::ik::v1::GetModelInfoResponse& info);

Result<poise::ik::v1::SolveRequest> solveRequestFromJson(const nlohmann::json& body);

Status checkRouteServed(const std::string& route, const std::string& hand, const poise::ik::v1::GetModelInfoResponse& info);

Result<uint64_t> seedFromQuery(const std::string& text);

Result<nlohmann::json> answerJson(const RobotModel& model, const poise::ik::v1::SolveResponse& answer);

Result<nlohmann::json> episodeJson(const RobotModel& model, const EpisodeRecord& episode);

}  // namespace poise::view
