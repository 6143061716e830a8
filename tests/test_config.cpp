// ConfigBinder: YAML and key=value overrides set the bound fields; errors name the key.
#include <fstream>

#include "common/environment.h"
#include "tests/test_support.h"

namespace poise {
namespace {

TEST(Config, YamlThenOverrides) {
  EnvConfig env;
  ConfigBinder b;
  env.bind(b);
  const std::string path = ::testing::TempDir() + "/cfg.yaml";
  std::ofstream(path) << "env:\n  action_bound: 0.03\n  hand: left\n  seed: 77\n";
  ASSERT_TRUE(b.loadYamlFile(path).ok());
  EXPECT_EQ(env.action_bound, 0.03);
  EXPECT_EQ(env.hand, "left");
  EXPECT_EQ(env.seed, 77u);
  ASSERT_TRUE(b.setAssignment("env.max_steps=20").ok());
  EXPECT_EQ(env.max_steps, 20);
  EXPECT_NE(b.dump().find("env.max_steps: 20"), std::string::npos);
}

TEST(Config, ErrorsNameTheKey) {
  EnvConfig env;
  ConfigBinder b;
  env.bind(b);
  EXPECT_NE(b.set("env.nope", "1").message().find("env.nope"), std::string::npos);
  const Status s = b.set("env.action_bound", "nan");
  EXPECT_NE(s.message().find("env.action_bound"), std::string::npos);
  EXPECT_EQ(env.action_bound, EnvConfig{}.action_bound);  // unchanged
  EXPECT_FALSE(b.set("env.max_steps", "1.5").ok());
  EXPECT_FALSE(b.set("env.seed", "-3").ok());
  const std::string path = ::testing::TempDir() + "/bad.yaml";
  std::ofstream(path) << "env:\n  kappa: [1, 2]\n";
  EXPECT_NE(b.loadYamlFile(path).message().find("env.kappa"), std::string::npos);
}

}  // namespace
}  // namespace poise
