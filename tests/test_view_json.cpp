// The web view's converter (deploy/view_json.h): the page's requests are checked field by field,
// the model it draws is the model (support polygon, hands, root pose), and an answer's per-step
// margin is the polygon's own signed distance.
#include <gtest/gtest.h>

#include <cmath>

#include "common/kinematics.h"
#include "common/support_polygon.h"
#include "deploy/view_json.h"
#include "tests/test_support.h"

namespace poise::view {
namespace {

using json = nlohmann::json;
namespace v1 = poise::ik::v1;

std::string errorOf(const json& body) {
  auto r = solveRequestFromJson(body);
  return r.ok() ? "" : r.status().message();
}

TEST(ViewJson, RequestErrorsNameTheField) {
  EXPECT_NE(errorOf(json::array()).find("request"), std::string::npos);
  EXPECT_NE(errorOf({{"goal", {0.1, 0.0, 0.5}}}).find("hand"), std::string::npos);
  EXPECT_NE(errorOf({{"hand", "right"}}).find("goal"), std::string::npos);
  EXPECT_NE(errorOf({{"hand", "right"}, {"goal", {0.1, 0.0}}}).find("goal"), std::string::npos);
  EXPECT_NE(errorOf({{"hand", "right"}, {"goal", {0.1, "y", 0.5}}}).find("goal[1]"), std::string::npos);
  EXPECT_NE(errorOf({{"hand", "right"}, {"goal", {0.1, 0.0, 0.5}}, {"tolerance", "small"}}).find("tolerance"), std::string::npos);
  EXPECT_NE(errorOf({{"hand", "right"}, {"goal", {0.1, 0.0, 0.5}}, {"route", "fastest"}}).find("route"), std::string::npos);
}

// {"route": 7} threw nlohmann's type_error out of the handler: HTTP 500 with an empty body.
TEST(ViewJson, RouteMustBeAString) {
  for (const json& route : {json(7), json(true), json::array({"policy"}), json(nullptr)}) {
    std::string error;
    EXPECT_NO_THROW(error = errorOf({{"hand", "right"}, {"goal", {0.1, 0.0, 0.5}}, {"route", route}})) << route.dump();
    EXPECT_NE(error.find("route"), std::string::npos) << route.dump() << ": " << error;
  }
}

// strtoull took "-1" as 2^64 - 1 (and " 1", "+1" as 1).
TEST(ViewJson, SeedIsDecimalDigitsWithinUint64) {
  for (const char* bad : {"-1", "+1", " 1", "1 ", "1.5", "1e3", "0x10", "", "18446744073709551616", "100000000000000000000"}) {
    auto seed = seedFromQuery(bad);
    ASSERT_FALSE(seed.ok()) << "'" << bad << "'";
    EXPECT_NE(seed.status().message().find("seed"), std::string::npos);
  }
  EXPECT_EQ(*seedFromQuery("0"), 0u);
  EXPECT_EQ(*seedFromQuery("007"), 7u);
  EXPECT_EQ(*seedFromQuery("18446744073709551615"), UINT64_MAX);
}

// Route "policy" on a server with no policy for the hand answered NOT_REACHED in 0 steps, no reason.
TEST(ViewJson, PolicyRouteNeedsAPolicyForTheHand) {
  v1::GetModelInfoResponse none, right_only;
  for (const char* hand : {"right", "left"}) {
    none.add_end_effectors()->set_name(hand);
    auto* e = right_only.add_end_effectors();
    e->set_name(hand);
    e->set_has_policy(std::string(hand) == "right");
  }
  EXPECT_TRUE(checkRouteServed("service", "right", none).ok());
  const Status no_policy = checkRouteServed("policy", "right", none);
  ASSERT_FALSE(no_policy.ok());
  EXPECT_NE(no_policy.message().find("route"), std::string::npos) << no_policy.message();
  EXPECT_NE(no_policy.message().find("no policy"), std::string::npos) << no_policy.message();
  EXPECT_TRUE(checkRouteServed("policy", "right", right_only).ok());
  const Status other_hand = checkRouteServed("policy", "left", right_only);
  ASSERT_FALSE(other_hand.ok());
  EXPECT_NE(other_hand.message().find("drives the right hand"), std::string::npos) << other_hand.message();
  const json m = modelJson(*test::defaultRobot(), right_only);
  EXPECT_TRUE(m["served"]["has_policy"]["right"].get<bool>());
  EXPECT_FALSE(m["served"]["has_policy"]["left"].get<bool>());
}

TEST(ViewJson, RequestRoutes) {
  auto service = solveRequestFromJson({{"hand", "left"}, {"goal", {0.1, 0.2, 0.5}}, {"tolerance", 0.002}});
  ASSERT_TRUE(service.ok()) << service.status().message();
  EXPECT_EQ(service->hand(), "left");
  EXPECT_DOUBLE_EQ(service->goal().y(), 0.2);
  EXPECT_DOUBLE_EQ(service->tolerance(), 0.002);
  EXPECT_TRUE(service->return_trajectory());
  EXPECT_EQ(service->policy_first_opt_case(), v1::SolveRequest::POLICY_FIRST_OPT_NOT_SET);  // the server's own order
  auto policy = solveRequestFromJson({{"hand", "right"}, {"goal", {0.1, 0.0, 0.5}}, {"route", "policy"}});
  ASSERT_TRUE(policy.ok());
  EXPECT_TRUE(policy->policy_first());
  EXPECT_FALSE(policy->refine());
}

TEST(ViewJson, ModelIsTheModel) {
  const RobotModelPtr model = test::defaultRobot();
  const json m = modelJson(*model, v1::GetModelInfoResponse());
  KinematicsData data(*model);
  forwardKinematics(*model, data, model->q_nominal);
  const SupportPolygon polygon = SupportPolygon::fromFeet(*model, data);
  ASSERT_EQ(m["support_polygon_W"].size(), polygon.vertices().size());
  for (size_t i = 0; i < polygon.vertices().size(); ++i) {
    EXPECT_DOUBLE_EQ(m["support_polygon_W"][i][0].get<double>(), polygon.vertices()[i].x());
    EXPECT_DOUBLE_EQ(m["support_polygon_W"][i][1].get<double>(), polygon.vertices()[i].y());
  }
  // The root pose the page places the URDF with, times the root-to-hand chain, is the hand in W.
  const json& X = m["X_W_root"];
  const Pose X_W_root = data.X_W_link[0];
  for (int r = 0; r < 3; ++r) EXPECT_DOUBLE_EQ(X[4 * r + 3].get<double>(), X_W_root.p[r]);
  const EndEffector& right = model->end_effectors[0];
  const Eigen::Vector3d p_W = data.X_W_link[right.link] * right.p_L_tip;
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(m["hands"][0]["p_W_nominal"][k].get<double>(), p_W[k], 1e-12);
  EXPECT_EQ(m["capsules"].size(), model->capsules.size());
  EXPECT_EQ(m["actuated_joints"].size(), static_cast<size_t>(model->numActuated()));
}

TEST(ViewJson, AnswerMarginsAreThePolygonsAndSizesAreChecked) {
  const RobotModelPtr model = test::defaultRobot();
  v1::SolveResponse answer;
  answer.set_status(v1::REACHED);
  const Eigen::VectorXd q = model->actuatedConfiguration(model->q_nominal);
  const Eigen::Vector2d zmps[2] = {{0.0, 0.05}, {0.2, 0.05}};  // inside, then beyond the toes
  for (const Eigen::Vector2d& z : zmps) {
    auto* t = answer.add_trajectory();
    for (int a = 0; a < q.size(); ++a) t->add_positions(q[a]);
    auto* h = answer.add_hand_path();
    h->set_x(0.1);
    auto* zp = answer.add_zmp_path();
    zp->set_x(z.x());
    zp->set_y(z.y());
  }
  for (int a = 0; a < q.size(); ++a) answer.add_q_final(q[a]);
  auto out = answerJson(*model, answer);
  ASSERT_TRUE(out.ok()) << out.status().message();
  KinematicsData data(*model);
  forwardKinematics(*model, data, model->q_nominal);
  const SupportPolygon polygon = SupportPolygon::fromFeet(*model, data);
  ASSERT_EQ((*out)["steps"].size(), 2u);
  EXPECT_DOUBLE_EQ((*out)["steps"][0]["margin"].get<double>(), polygon.signedDistance(zmps[0]));
  EXPECT_GT((*out)["steps"][0]["margin"].get<double>(), 0.0);
  EXPECT_LT((*out)["steps"][1]["margin"].get<double>(), 0.0);
  EXPECT_EQ((*out)["status"], "REACHED");

  answer.add_q_final(0.0);  // one value too many: another robot's answer
  auto wrong = answerJson(*model, answer);
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("q_final"), std::string::npos);
  answer.add_hand_path();
  EXPECT_NE(answerJson(*model, answer).status().message().find("hand_path"), std::string::npos);
}

}  // namespace
}  // namespace poise::view
