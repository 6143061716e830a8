// ConfigBinder: YAML and key=value overrides set the bound fields; errors name the key. Process
// flags (common/cli_flags.h): aliases become config assignments, --set comes last, errors name the flag.
#include <fstream>

#include "common/cli_flags.h"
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

// argv as the processes get it.
struct Argv {
  explicit Argv(std::vector<std::string> a) : args(std::move(a)) {
    for (std::string& s : args) ptrs.push_back(s.data());
  }
  int argc() const { return static_cast<int>(ptrs.size()); }
  char** argv() { return ptrs.data(); }
  std::vector<std::string> args;
  std::vector<char*> ptrs;
};

TEST(CliFlags, AliasesBecomeAssignmentsAndSetComesLast) {
  const std::vector<std::pair<std::string, std::string>> aliases = {{"--id", "actor.id"}, {"--env-state", "env.state"}};
  Argv a({"poise-actor", "--set", "env.state=paper", "--env-state=precise", "--robot", "r.yaml", "--id", "3"});
  auto parsed = cli::parseProcessFlags(a.argc(), a.argv(), {"--robot"}, aliases);
  ASSERT_TRUE(parsed.ok()) << parsed.status().message();
  EXPECT_EQ(parsed->flags.get("--robot"), "r.yaml");
  EXPECT_EQ(parsed->assignments, (std::vector<std::string>{"actor.id=3", "env.state=precise", "env.state=paper"}));
  // Applied in order, the explicit --set wins.
  EnvConfig env;
  ConfigBinder b;
  env.bind(b);
  for (const std::string& kv : parsed->assignments) {
    if (kv.rfind("env.", 0) == 0) {
      ASSERT_TRUE(b.setAssignment(kv).ok());
    }
  }
  EXPECT_EQ(env.state, "paper");
}

TEST(CliFlags, BadCommandLinesNameTheFlag) {
  auto error = [](std::vector<std::string> args) {
    args.insert(args.begin(), "poise-x");
    Argv a(args);
    auto parsed = cli::parseProcessFlags(a.argc(), a.argv(), {"--robot"}, {{"--id", "actor.id"}});
    return parsed.ok() ? std::string() : parsed.status().message();
  };
  EXPECT_NE(error({"--bogus", "1"}).find("--bogus: unknown flag"), std::string::npos);
  EXPECT_NE(error({"--robot"}).find("--robot: missing value"), std::string::npos);
  EXPECT_NE(error({"--id", "1", "--id", "2"}).find("--id: given twice"), std::string::npos);
  EXPECT_NE(error({"stray"}).find("unexpected argument stray"), std::string::npos);
  EXPECT_EQ(error({"--set", "a=1", "--set", "b=2"}), "");
  Argv ranged({"poise-x", "--prefetch", "99"});
  auto parsed = cli::parseProcessFlags(ranged.argc(), ranged.argv(), {"--prefetch"}, {});
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed->flags.getIntInRange("--prefetch", 2, 64, 8).status().message(),
            "--prefetch: expected an integer in [2, 64], got '99'");
  EXPECT_EQ(*parsed->flags.getIntInRange("--other", 2, 64, 8), 8);
  Argv help({"poise-x", "--robot", "r", "-h"});
  EXPECT_TRUE(cli::wantsHelp(help.argc(), help.argv()));
  Argv plain({"poise-x", "--robot", "r"});
  EXPECT_FALSE(cli::wantsHelp(plain.argc(), plain.argv()));
}

}  // namespace
}  // namespace poise
