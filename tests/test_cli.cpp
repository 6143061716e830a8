// `poise robot` end to end as a process: JSON fields, overrides, and clear errors with exit code 2;
// `poise eval --table` (paper Table I layout) over several run folders; `poise learn` stopped by
// SIGINT ends cleanly and resumes.
#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <thread>

#include "tests/child_process.h"
#include "tests/test_support.h"

namespace poise {
namespace {

struct ProcResult {
  int code;
  std::string out;
};

// A shell command line, stdout and stderr together.
ProcResult runShell(const std::string& command) {
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WEXITSTATUS(status), out};
}

ProcResult run(const std::string& args) { return runShell(std::string(POISE_BIN_DIR) + "/poise " + args); }

// `poise robot check`: exit 0 and "clean" for the shipped robot, exit 2 with every problem (its
// field and a suggestion) for a copy whose base sole is upside down; `poise robot frames --json`
// gives every link, the base sole's foot on the ground plane.
TEST(Cli, RobotCheckAndFrames) {
  const ProcResult clean = run("robot check --robot " + test::defaultRobotPath() + " --json --samples 200");
  ASSERT_EQ(clean.code, 0) << clean.out;
  EXPECT_TRUE(nlohmann::json::parse(clean.out)["clean"].get<bool>()) << clean.out;

  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / ("poise_check_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::string yaml = test::slurp(test::defaultRobotPath());
  const std::string up = "up: [0, 0, 1], length: 0.14";
  for (size_t at = yaml.find(up); at != std::string::npos; at = yaml.find(up, at + 1)) yaml.replace(at, up.size(), "up: [0, 0, -1], length: 0.14");
  std::ofstream(dir / "robot.yaml") << yaml;
  std::filesystem::copy_file(std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf", dir / "poise_humanoid.urdf",
                             std::filesystem::copy_options::overwrite_existing);
  const ProcResult broken = run("robot check --robot " + (dir / "robot.yaml").string() + " --json --samples 200");
  EXPECT_EQ(broken.code, 2) << broken.out;
  const auto j = nlohmann::json::parse(broken.out);
  EXPECT_FALSE(j["clean"].get<bool>());
  ASSERT_FALSE(j["problems"].empty()) << broken.out;
  EXPECT_EQ(j["problems"][0]["field"], "feet.right.up") << broken.out;
  EXPECT_FALSE(j["problems"][0]["suggestion"].get<std::string>().empty());
  const ProcResult text = run("robot check --robot " + (dir / "robot.yaml").string() + " --samples 200");
  EXPECT_EQ(text.code, 2);
  EXPECT_NE(text.out.find("suggestion: up:"), std::string::npos) << text.out;
  std::filesystem::remove_all(dir);

  const ProcResult frames = run("robot frames --robot " + test::defaultRobotPath() + " --json");
  ASSERT_EQ(frames.code, 0) << frames.out;
  const auto f = nlohmann::json::parse(frames.out);
  ASSERT_EQ(f["links"].size(), 28u) << frames.out;  // 27 joints below the root
  for (const auto& l : f["links"])
    if (l["link"] == "r_foot") EXPECT_NEAR(l["X_W"]["p"][2].get<double>(), 0.04, 1e-9) << l.dump();  // the sole is 4 cm below it
}

// `poise robot init`: a draft from the default robot's URDF, which `check` then finds clean (the
// pairs that overlap everywhere already in its ignore_pairs); it never overwrites a file.
TEST(Cli, RobotInitWritesACleanDraftAndKeepsExistingFiles) {
  const std::string out = ::testing::TempDir() + "/init_" + std::to_string(::getpid()) + ".yaml";
  std::filesystem::remove(out);
  const ProcResult r = run("robot init --urdf " + std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("- clean"), std::string::npos) << r.out;
  const ProcResult checked = run("robot check --robot " + out + " --samples 300");
  EXPECT_EQ(checked.code, 0) << checked.out;
  const ProcResult again = run("robot init --urdf " + std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf --out " + out);
  EXPECT_EQ(again.code, 2) << again.out;
  EXPECT_NE(again.out.find("exists"), std::string::npos) << again.out;
  std::filesystem::remove(out);
}

TEST(Cli, RobotJsonHasTheDocumentedFields) {
  const ProcResult r = run("robot --robot " + test::defaultRobotPath() + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["dof_total"], 27);
  EXPECT_EQ(j["actuated_joints"].size(), 13u);
  EXPECT_EQ(j["actuated_joints"][0], "abs_y");
  for (const char* k : {"mass", "height", "com", "end_effectors", "zmp", "support_polygon", "stability_margin", "stable",
                        "min_collision_distance"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_TRUE(j["stable"].get<bool>());
  EXPECT_EQ(j["end_effectors"]["right"].size(), 3u);
  // Static ZMP equals the CoM projection.
  EXPECT_DOUBLE_EQ(j["zmp"][0].get<double>(), j["com"][0].get<double>());
}

TEST(Cli, JointOverrideMovesTheHand) {
  const ProcResult a = run("robot --json");
  const ProcResult b = run("robot --json --q r_shoulder_y=-1.5");
  ASSERT_EQ(a.code, 0) << a.out;
  ASSERT_EQ(b.code, 0) << b.out;
  const auto ja = nlohmann::json::parse(a.out), jb = nlohmann::json::parse(b.out);
  EXPECT_GT(jb["end_effectors"]["right"][0].get<double>(), ja["end_effectors"]["right"][0].get<double>() + 0.05);
  EXPECT_EQ(ja["end_effectors"]["left"], jb["end_effectors"]["left"]);
}

TEST(Cli, BadInputGivesOneLineAndExitTwo) {
  struct Case {
    std::string args, needle;
  };
  for (const Case& c : std::vector<Case>{{"robot --robot /no/such.yaml --json", "/no/such.yaml"},
                                         {"robot --q no_joint=0.1", "no_joint"},
                                         {"robot --q abs_y=nan", "abs_y"},
                                         {"robot --q abs_y=1e9", "outside the joint limits"},
                                         {"robot --q abs_y", "NAME=RAD"},
                                         {"robot --bogus", "--bogus"},
                                         {"eval --baseline dls-guarded --baseline-ramp-on both", "--baseline-ramp-on"},
                                         {"eval --table /tmp --trials-csv /tmp/t.csv", "--trials-csv: not with --table"},
                                         {"eval --goal 0.1 0.0 0.5", "--goal: needs --policy"},
                                         {"eval --policy " + std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin --goal 0.1 a 0.5", "--goal Y"},
                                         {"eval --policy " + std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin --goal 0.1 0 0.5 --tolerance 5", "--tolerance"},
                                         {"view --listen 127.0.0.1:0", "--server"},
                                         {"view --server 127.0.0.1:1 --listen nowhere", "--listen"}}) {
    const ProcResult r = run(c.args);
    EXPECT_EQ(r.code, 2) << c.args << ": " << r.out;
    EXPECT_NE(r.out.find(c.needle), std::string::npos) << c.args << ": " << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  }
}

// `poise view` refuses to draw a robot the IK server does not serve, naming both.
TEST(Cli, ViewRefusesAnotherRobotsServer) {
  const std::string bin = POISE_BIN_DIR, op3 = std::string(POISE_MODELS_DIR) + "/robots/robotis_op3/robotis_op3.yaml";
  const ProcResult r = runShell("(out=$(mktemp); " + bin + "/poise-ik-server --port 0 --robot " + op3 + " --policy none > $out 2> /dev/null & pid=$!; " +
                                "for i in $(seq 100); do grep -q listening $out && break; sleep 0.1; done; " +
                                "addr=$(awk '/listening on/ {print $3}' $out); " + bin + "/poise view --server $addr --listen 127.0.0.1:0; " +
                                "code=$?; kill $pid; wait $pid 2> /dev/null; rm -f $out; exit $code)");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("--robot"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("robotis_op3"), std::string::npos) << r.out;
}

// `poise eval --trials-csv`: one row per trial that agrees with the report: its success count at
// 1 cm is the rows with final error under 1 cm and no unsafe step; the JSON names the ramp.
TEST(Cli, EvalTrialsCsvAgreesWithTheReport) {
  namespace fs = std::filesystem;
  const fs::path root = fs::path(::testing::TempDir()) / "poise_trials_csv";
  fs::create_directories(root);
  const ProcResult r = run("eval --baseline dls-guarded --baseline-ramp-on sum --trials 30 --seed 5 --json --trials-csv " +
                           (root / "trials.csv").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const auto report = nlohmann::json::parse(r.out);
  EXPECT_EQ(report["baseline"]["ramp_on"], "sum");
  std::ifstream in(root / "trials.csv");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "trial,start_error_m,final_error_m,min_error_m,steps,unstable_steps,colliding_steps,first_unsafe_step,joints_at_limit");
  int rows = 0, successes = 0;
  while (std::getline(in, line)) {
    double start, final_error, min_error;
    int trial, steps, unstable, colliding, first_unsafe, at_limit;
    ASSERT_EQ(std::sscanf(line.c_str(), "%d,%lf,%lf,%lf,%d,%d,%d,%d,%d", &trial, &start, &final_error, &min_error, &steps, &unstable,
                          &colliding, &first_unsafe, &at_limit), 9) << line;
    EXPECT_EQ(trial, rows);
    EXPECT_LE(min_error, std::min(start, final_error));
    EXPECT_EQ(first_unsafe < 0, unstable + colliding == 0) << line;
    successes += final_error < 0.01 && first_unsafe < 0;
    ++rows;
  }
  EXPECT_EQ(rows, 30);
  EXPECT_DOUBLE_EQ(report["success_rate"]["0.01"].get<double>(), successes / 30.0);
  fs::remove_all(root);
}

// `poise eval --table`: checkpoints of several runs at nearly the same env steps (the service's
// learner evaluates a few dozen steps past each mark) share a row; min / max / mean over seeds.
// A run counts once per row, even when (resumed) it wrote two checkpoints that round alike, and
// its policy_best.bin is not read as a checkpoint. A `poise train` run folder (summary.json, the
// checkpoints in learner/) is read like a `poise learn` one; a missing folder or one without
// checkpoints is an error naming it.
TEST(Cli, EvalTableGroupsNearbyCheckpointsAcrossRuns) {
  namespace fs = std::filesystem;
  const fs::path root = fs::path(::testing::TempDir()) / "poise_table";
  fs::remove_all(root);
  const std::string policy = std::string(POISE_MODELS_DIR) + "/poise_fast_policy.bin";
  const std::pair<const char*, const char*> runs[] = {{"a", "policy_25012.bin"}, {"b", "policy_24990.bin"}, {"c", "policy_25000.bin"}};
  std::string args = "eval --trials 20 --seed 3 --out " + (root / "table.json").string();
  for (const auto& [run_dir, name] : runs) {
    // Run b is a `poise train` run: its checkpoints are in learner/.
    const fs::path folder = std::string(run_dir) == "b" ? root / run_dir / "learner" : root / run_dir;
    fs::create_directories(folder);
    fs::copy_file(policy, folder / name);
    if (std::string(run_dir) == "b") std::ofstream(root / run_dir / "summary.json") << "{}\n";
    args += " --table " + (root / run_dir).string();
  }
  fs::create_directories(root / "c");
  fs::copy_file(policy, root / "c" / "policy_50031.bin");
  fs::copy_file(policy, root / "c" / "policy_50108.bin");  // the resumed run's first checkpoint
  fs::copy_file(policy, root / "c" / "policy_best.bin");   // a copy of one of them, not a checkpoint of its own
  const ProcResult r = run(args);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream in(root / "table.json");
  const nlohmann::json rows = nlohmann::json::parse(in);
  ASSERT_EQ(rows.size(), 2u) << rows.dump();
  EXPECT_EQ(rows[0]["env_steps"].get<int64_t>(), 25000);
  EXPECT_EQ(rows[0]["seeds"].get<int>(), 3);
  EXPECT_EQ(rows[1]["env_steps"].get<int64_t>(), 50000);
  EXPECT_EQ(rows[1]["seeds"].get<int>(), 1);
  // The same policy in every run: min = max = mean.
  for (const char* tol : {"0.01", "0.02", "0.05"}) {
    EXPECT_EQ(rows[0][tol]["min"].get<double>(), rows[0][tol]["max"].get<double>());
    EXPECT_DOUBLE_EQ(rows[0][tol]["mean"].get<double>(), rows[0][tol]["min"].get<double>());
  }
  const ProcResult missing = run("eval --trials 5 --table " + (root / "nosuch").string());
  EXPECT_EQ(missing.code, 2) << missing.out;
  EXPECT_NE(missing.out.find((root / "nosuch").string() + ": no such run folder"), std::string::npos) << missing.out;
  fs::create_directories(root / "empty");
  const ProcResult empty = run("eval --trials 5 --table " + (root / "empty").string());
  EXPECT_EQ(empty.code, 2) << empty.out;
  EXPECT_NE(empty.out.find("no checkpoints"), std::string::npos) << empty.out;
  fs::remove_all(root);
}

// Ctrl-C during `poise learn` stops at the next episode boundary with the final evaluation, the
// checkpoint and the summary (stop_reason SIGINT, exit 0), and the checkpoint resumes the run.
TEST(Cli, LearnStoppedBySigintEndsCleanlyAndResumes) {
  namespace fs = std::filesystem;
  using namespace std::chrono_literals;
  const fs::path dir = fs::path(::testing::TempDir()) / ("poise_learn_stop_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::vector<std::string> small = {"--set", "learner.hidden=32,32", "--set", "learner.batch_size=32",
                                          "--set", "train.warmup_steps=500", "--set", "train.eval_trials=5",
                                          "--out", dir.string()};
  std::vector<std::string> args = {"learn", "--preset", "fast", "--steps", "1000000"};
  args.insert(args.end(), small.begin(), small.end());
  nlohmann::json first;
  {
    test::ChildProcess learn("poise", args, dir.string() + ".log");
    ASSERT_GT(learn.pid(), 0);
    // config.txt is written once the run (and its signal handling) is set up.
    for (int i = 0; i < 600 && !fs::exists(dir / "config.txt"); ++i) std::this_thread::sleep_for(50ms);
    ASSERT_TRUE(fs::exists(dir / "config.txt")) << test::slurp(dir.string() + ".log");
    std::this_thread::sleep_for(1s);  // into the first episodes
    ASSERT_EQ(::kill(learn.pid(), SIGINT), 0);
    ASSERT_TRUE(learn.waitExit(60s)) << test::slurp(dir.string() + ".log");
    ASSERT_TRUE(learn.exitedWith(0)) << test::slurp(dir.string() + ".log");
    std::ifstream in(dir / "summary.json");
    first = nlohmann::json::parse(in);
  }
  EXPECT_EQ(first["stop_reason"], "SIGINT") << first.dump();
  const int64_t stopped_at = first["env_steps"].get<int64_t>();
  EXPECT_GT(stopped_at, 0);
  EXPECT_LT(stopped_at, 1000000);
  EXPECT_TRUE(fs::exists(dir / "checkpoint.bin"));
  EXPECT_TRUE(fs::exists(dir / "policy.bin"));
  EXPECT_EQ(first["best_env_steps"].get<int64_t>(), stopped_at) << first.dump();  // its one evaluation
  // The run's result beside its classical base on the same trials, with a verdict either way.
  EXPECT_EQ(first["result"]["policy_path"], first["best_policy"]) << first.dump();
  EXPECT_EQ(first["result"]["beats_base"].get<bool>(),
            first["result"]["success"].get<double>() > first["result"]["base_success"].get<double>()) << first.dump();
  EXPECT_NE(first["result"]["verdict"].get<std::string>().find("classical base"), std::string::npos) << first.dump();

  args = {"learn", "--preset", "fast", "--steps", std::to_string(stopped_at + 300), "--resume", (dir / "checkpoint.bin").string()};
  args.insert(args.end(), small.begin(), small.end());
  test::ChildProcess resumed("poise", args, dir.string() + ".resume.log");
  ASSERT_TRUE(resumed.waitExit(120s)) << test::slurp(dir.string() + ".resume.log");
  ASSERT_TRUE(resumed.exitedWith(0)) << test::slurp(dir.string() + ".resume.log");
  std::ifstream in(dir / "summary.json");
  const nlohmann::json second = nlohmann::json::parse(in);
  EXPECT_EQ(second["stop_reason"], "steps") << second.dump();
  EXPECT_GE(second["env_steps"].get<int64_t>(), stopped_at + 300) << second.dump();
  EXPECT_GT(second["updates"].get<int64_t>(), first["updates"].get<int64_t>()) << second.dump();

  // The same --out without --resume would mix a fresh learner with the old files: refused, and
  // nothing of the run is touched; --overwrite starts over.
  args = {"learn", "--preset", "fast", "--steps", "300"};
  args.insert(args.end(), small.begin(), small.end());
  const std::string evals_before = test::slurp((dir / "evals.csv").string());
  {
    test::ChildProcess again("poise", args, dir.string() + ".again.log");
    ASSERT_TRUE(again.waitExit(60s));
    EXPECT_TRUE(again.exitedWith(2)) << test::slurp(dir.string() + ".again.log");
    EXPECT_NE(test::slurp(dir.string() + ".again.log").find("holds an earlier run"), std::string::npos)
        << test::slurp(dir.string() + ".again.log");
    EXPECT_EQ(test::slurp((dir / "evals.csv").string()), evals_before);
  }
  args.push_back("--overwrite");
  test::ChildProcess over("poise", args, dir.string() + ".again.log");
  ASSERT_TRUE(over.waitExit(120s)) << test::slurp(dir.string() + ".again.log");
  EXPECT_TRUE(over.exitedWith(0)) << test::slurp(dir.string() + ".again.log");
  EXPECT_FALSE(fs::exists(dir / ("policy_" + std::to_string(stopped_at) + ".bin"))) << "the earlier run's policies are gone";
  fs::remove_all(dir);
  fs::remove(dir.string() + ".log");
  fs::remove(dir.string() + ".resume.log");
  fs::remove(dir.string() + ".again.log");
}

// The models folder moves with the binaries: a copy of `poise` in PREFIX/bin with the models in
// PREFIX/share/poise/models reads those (the copy's config, which differs by a comment line: the
// same robot, so the same fingerprint), and POISE_MODELS_DIR overrides both; a folder without the robot is an error
// naming the file.
TEST(Cli, ModelsFolderFollowsTheInstallAndTheVariable) {
  namespace fs = std::filesystem;
  const fs::path prefix = fs::path(::testing::TempDir()) / ("poise_prefix_" + std::to_string(::getpid()));
  fs::remove_all(prefix);
  fs::create_directories(prefix / "bin");
  fs::create_directories(prefix / "share" / "poise" / "models");
  fs::copy_file(std::string(POISE_BIN_DIR) + "/poise", prefix / "bin" / "poise");
  fs::permissions(prefix / "bin" / "poise", fs::perms::owner_all);
  const fs::path models = prefix / "share" / "poise" / "models";
  fs::copy_file(std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf", models / "poise_humanoid.urdf");
  {
    std::ifstream in(std::string(POISE_MODELS_DIR) + "/poise_humanoid.yaml");
    std::ofstream out(models / "poise_humanoid.yaml");
    out << in.rdbuf() << "# the installed copy\n";
  }
  auto runIn = [&](const std::string& env) { return runShell(env + " " + (prefix / "bin" / "poise").string() + " robot --json"); };
  const ProcResult shipped = run("robot --json");
  const ProcResult installed = runIn("env -u POISE_MODELS_DIR");
  ASSERT_EQ(shipped.code, 0) << shipped.out;
  ASSERT_EQ(installed.code, 0) << installed.out;
  const auto fp = [](const std::string& out) { return nlohmann::json::parse(out)["config"].get<std::string>(); };
  EXPECT_EQ(fp(installed.out), (models / "poise_humanoid.yaml").string());  // the copy's YAML, not the source tree's
  // A comment is no change of robot: the semantic fingerprint stays, printed in hex.
  EXPECT_EQ(nlohmann::json::parse(installed.out)["fingerprint"], nlohmann::json::parse(shipped.out)["fingerprint"]);
  EXPECT_EQ(nlohmann::json::parse(shipped.out)["fingerprint"].get<std::string>().rfind("0x", 0), 0u) << shipped.out;
  const ProcResult variable = runIn("POISE_MODELS_DIR=" + std::string(POISE_MODELS_DIR));
  ASSERT_EQ(variable.code, 0) << variable.out;
  EXPECT_EQ(fp(variable.out), fp(shipped.out));
  const ProcResult missing = runIn("POISE_MODELS_DIR=" + (prefix / "nowhere").string());
  EXPECT_EQ(missing.code, 2) << missing.out;
  EXPECT_NE(missing.out.find((prefix / "nowhere" / "poise_humanoid.yaml").string()), std::string::npos) << missing.out;
  fs::remove_all(prefix);
}

// Every subcommand and every program answers --help with its own usage and exit 0 (not the
// global list); an unknown command is bad input, --help or not; the usages name the flags the
// commands take.
TEST(Cli, EveryCommandAnswersHelp) {
  for (const char* cmd : {"robot", "episode", "learn", "eval", "train", "ik", "stats", "view", "report", "policy"}) {
    const ProcResult r = run(std::string(cmd) + " --help");
    EXPECT_EQ(r.code, 0) << cmd << ": " << r.out;
    EXPECT_NE(r.out.find("usage"), std::string::npos) << cmd << ": " << r.out;
    EXPECT_NE(r.out.find(std::string("usage: poise ") + cmd == "usage: poise report" ? "usage: poise report" : std::string("poise ") + cmd), std::string::npos) << cmd << ": " << r.out;
    if (std::string(cmd) != "eval") {
      EXPECT_EQ(r.out.find("  eval "), std::string::npos) << cmd << " printed the global usage: " << r.out;
    }
  }
  const ProcResult unknown = run("nosuch --help");
  EXPECT_EQ(unknown.code, 2) << unknown.out;
  EXPECT_NE(unknown.out.find("unknown command 'nosuch'"), std::string::npos) << unknown.out;
  const ProcResult train = run("train --help"), ik = run("ik --help"), learn = run("learn --help");
  for (const char* flag : {"--resume", "--overwrite"}) EXPECT_NE(train.out.find(flag), std::string::npos) << flag << ": " << train.out;
  for (const char* flag : {"--trajectory", "--no-refine", "--tls-server-name"}) EXPECT_NE(ik.out.find(flag), std::string::npos) << flag;
  EXPECT_NE(learn.out.find("--overwrite"), std::string::npos) << learn.out;
  for (const char* program : {"poise-replay", "poise-learner", "poise-actor", "poise-ik-server", "poise-learn", "poise-stats"}) {
    const ProcResult r = runShell(std::string(POISE_BIN_DIR) + "/" + program + " --help");
    EXPECT_EQ(r.code, 0) << program << ": " << r.out;
    EXPECT_NE(r.out.find("usage"), std::string::npos) << program << ": " << r.out;
  }
}

TEST(Cli, PoppyRobot) {
  POISE_REQUIRE_POPPY();
  const ProcResult r = run("robot --robot " + test::poppyConfigPath() + " --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["dof_total"], 25);
  EXPECT_NEAR(j["mass"].get<double>(), 2.6075, 1e-4);
}

}  // namespace
}  // namespace poise
