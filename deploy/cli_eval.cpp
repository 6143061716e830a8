// `poise eval`: the paper's Table I measure for a policy file, a classical yardstick, or every
// checkpoint of several runs. Eigen only (no LibTorch).
#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "actor/evaluation.h"
#include "common/atomic_file.h"
#include "common/cli_flags.h"
#include "deploy/eval_report_json.h"
#include "deploy/view_json.h"

namespace poise::cli {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

// One row per trial, for finding out why trials fail.
std::string trialsCsv(const EvalReport& r) {
  std::string csv = "trial,start_error_m,final_error_m,min_error_m,steps,unstable_steps,colliding_steps,first_unsafe_step,joints_at_limit\n";
  char row[256];
  for (size_t t = 0; t < r.per_trial.size(); ++t) {
    const TrialRecord& x = r.per_trial[t];
    std::snprintf(row, sizeof row, "%zu,%.6f,%.6f,%.6f,%d,%d,%d,%d,%d\n", t, x.start_error, x.final_error, x.min_error, x.steps,
                  x.unstable_steps, x.colliding_steps, x.first_unsafe_step, x.joints_at_limit);
    csv += row;
  }
  return csv;
}

// Policies of one run at each evaluation point: policy_<steps>.bin -> steps.
// The checkpoints policy_<env_steps>.bin of a run folder: a `poise learn` run's own folder, or a
// `poise train` run's (they are in its learner/). A missing folder, or one without checkpoints,
// is an error naming it (a Table I row silently missing a seed would read as another result).
Result<std::map<int64_t, std::string>> runCheckpoints(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return notFound("--table: " + dir + ": no such run folder");
  const fs::path folder = fs::exists(fs::path(dir) / "summary.json") && fs::is_directory(fs::path(dir) / "learner") ? fs::path(dir) / "learner" : fs::path(dir);
  std::map<int64_t, std::string> out;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("policy_", 0) != 0 || name.size() <= 11 || name.substr(name.size() - 4) != ".bin") continue;
    const std::string steps = name.substr(7, name.size() - 11);  // not policy_best.bin
    if (steps.find_first_not_of("0123456789") == std::string::npos) out[std::stoll(steps)] = e.path().string();
  }
  if (out.empty()) return invalidArgument("--table: " + folder.string() + ": no checkpoints (policy_<env_steps>.bin)");
  return out;
}

}  // namespace

int evalCommand(int argc, char** argv) {
  std::vector<char*> rest;
  auto goal = takeTripleFlag(argc, argv, 2, "--goal", &rest);
  if (!goal.ok()) return fail("eval", goal.status());
  Flags flags({"--policy", "--robot", "--trials", "--seed", "--out", "--baseline", "--baseline-speed", "--baseline-ramp", "--baseline-limit-gain", "--baseline-ramp-on", "--trials-csv", "--tolerance"}, {"--table"},
              {"--json", "--shield", "--versus-base"});
  if (Status st = flags.parse(static_cast<int>(rest.size()), rest.data(), 2); !st.ok()) return fail("eval", st);
  auto model = loadRobotModel(flags.get("--robot", defaultRobotConfigPath()));
  if (!model.ok()) return fail("eval", model.status());
  if (goal->given) {
    // One episode from the nominal pose towards the goal, every step recorded in the web view's
    // answer form (deploy/view_json.h), for drawing it next to the IK service's answer.
    if (!flags.has("--policy")) return fail("eval", invalidArgument("--goal: needs --policy FILE (the policy whose episode is recorded)"));
    auto tolerance = flags.getDouble("--tolerance", 0.01);
    if (!tolerance.ok()) return fail("eval", tolerance.status());
    if (!(*tolerance >= 1e-5 && *tolerance <= 0.1)) return fail("eval", invalidArgument("--tolerance: must be in [1e-5, 0.1] m"));
    auto policy = loadPolicy(flags.get("--policy"), (*model)->fingerprint);
    if (!policy.ok()) return fail("eval", policy.status());
    const Eigen::Vector3d p_W_goal(goal->v[0], goal->v[1], goal->v[2]);
    auto episode = rolloutPolicy(*policy, *model, EnvConfig{}, (*model)->actuatedConfiguration((*model)->q_nominal), p_W_goal, *tolerance,
                                 flags.has("--shield"));
    if (!episode.ok()) return fail("eval", episode.status());
    auto out = view::episodeJson(**model, *episode);
    if (!out.ok()) return fail("eval", out.status());
    (*out)["goal"] = {p_W_goal.x(), p_W_goal.y(), p_W_goal.z()};
    (*out)["hand"] = policy->meta().hand;
    (*out)["route"] = flags.has("--shield") ? "policy, shielded" : "policy, raw";
    (*out)["policy"] = flags.get("--policy");
    (*out)["tolerance"] = *tolerance;
    if (flags.has("--out")) {
      if (Status st = writeFileAtomically(flags.get("--out"), out->dump(1) + "\n"); !st.ok()) return fail("eval", st);
    } else {
      std::printf("%s\n", out->dump().c_str());
    }
    std::fprintf(stderr, "%s after %zu steps, error %.2f mm, min ZMP margin %.1f mm%s\n", (*out)["status"].get<std::string>().c_str(),
                 episode->q.size() - 1, 1000 * episode->final_error, 1000 * (*out)["min_stability_margin"].get<double>(),
                 episode->first_unsafe_step < 0 ? "" : (", first unsafe step " + std::to_string(episode->first_unsafe_step)).c_str());
    return kExitOk;
  }
  auto trials = flags.getInt("--trials", 100);
  auto seed = flags.getInt("--seed", 20240);
  if (!trials.ok()) return fail("eval", trials.status());
  if (!seed.ok()) return fail("eval", seed.status());
  if (*trials <= 0 || *trials > 100000) return fail("eval", invalidArgument("--trials: must be in 1..100000"));
  EvalOptions opt;
  opt.trials = *trials;
  opt.seed = static_cast<uint64_t>(*seed);
  opt.shield = flags.has("--shield");

  if (!flags.all("--table").empty()) {
    if (flags.has("--trials-csv")) return fail("eval", invalidArgument("--trials-csv: not with --table (it records one evaluation's trials)"));
    // Paper Table I: several training seeds (run folders), min / max / mean success per checkpoint.
    // Checkpoints are grouped by env steps rounded to the nearest 1,000: the service's learner
    // evaluates at the replay's count, a few dozen steps past each mark. Each run counts once per
    // group: a resumed run can write two checkpoints that round alike (the later one is taken).
    std::map<int64_t, std::vector<std::array<double, 3>>> by_steps;
    for (const std::string& dir : flags.all("--table")) {
      std::map<int64_t, std::string> run_by_steps;
      auto checkpoints = runCheckpoints(dir);
      if (!checkpoints.ok()) return fail("eval", checkpoints.status());
      for (const auto& [exact_steps, path] : *checkpoints) run_by_steps[(exact_steps + 500) / 1000 * 1000] = path;
      for (const auto& [steps, path] : run_by_steps) {
        auto p = loadPolicy(path, (*model)->fingerprint);
        if (!p.ok()) return fail("eval", p.status());
        auto rep = evaluatePolicy(*p, *model, EnvConfig{}, opt);
        if (!rep.ok()) return fail("eval", rep.status());
        by_steps[steps].push_back({rep->success_rate[0], rep->success_rate[1], rep->success_rate[2]});
      }
    }
    json rows = json::array();
    std::printf("%-10s %-5s  %-23s %-23s %-23s\n", "env_steps", "seeds", "1 cm min/max/mean", "2 cm min/max/mean", "5 cm min/max/mean");
    for (const auto& [steps, results] : by_steps) {
      json row = {{"env_steps", steps}, {"seeds", results.size()}};
      std::printf("%-10lld %-5zu ", static_cast<long long>(steps), results.size());
      const char* keys[3] = {"0.01", "0.02", "0.05"};
      for (int k = 0; k < 3; ++k) {
        double lo = 1, hi = 0, sum = 0;
        for (const auto& r : results) lo = std::min(lo, r[k]), hi = std::max(hi, r[k]), sum += r[k];
        row[keys[k]] = {{"min", lo}, {"max", hi}, {"mean", sum / results.size()}};
        std::printf(" %5.1f%% %5.1f%% %6.2f%%   ", 100 * lo, 100 * hi, 100 * sum / results.size());
      }
      std::printf("\n");
      rows.push_back(row);
    }
    if (flags.has("--out"))
      if (Status st = writeFileAtomically(flags.get("--out"), rows.dump(2) + "\n"); !st.ok()) return fail("eval", st);
    return kExitOk;
  }

  json out;
  EvalReport rep;
  if (flags.has("--versus-base") && flags.has("--baseline"))
    return fail("eval", invalidArgument("--versus-base: compares a --policy with its own base, not with --baseline"));
  if (flags.has("--baseline")) {
    // The classical yardstick (actor/dls_baseline.h) on the same trials.
    const std::string controller = flags.get("--baseline");
    if (!isDlsController(controller))
      return fail("eval", invalidArgument("--baseline: expected 'dls', 'dls-balanced' or 'dls-guarded', got '" + controller + "'"));
    const std::string ramp_on = flags.get("--baseline-ramp-on", "hand");
    if (ramp_on != "hand" && ramp_on != "sum")
      return fail("eval", invalidArgument("--baseline-ramp-on: expected 'hand' or 'sum', got '" + ramp_on + "'"));
    DlsBaselineConfig bc = dlsBaseConfigFor(controller, DlsBaselineConfig{}.speed, DlsBaselineConfig{}.ramp_steps, 0.0, ramp_on == "sum");
    auto speed = flags.getDouble("--baseline-speed", bc.speed);
    auto ramp = flags.getIntInRange("--baseline-ramp", 0, 100000, bc.ramp_steps);
    auto limit_gain = flags.getDouble("--baseline-limit-gain", bc.limit_gain);
    if (!speed.ok()) return fail("eval", speed.status());
    if (!ramp.ok()) return fail("eval", ramp.status());
    if (!limit_gain.ok()) return fail("eval", limit_gain.status());
    if (!(*limit_gain >= 0.0 && *limit_gain <= 2.0))
      return fail("eval", invalidArgument("--baseline-limit-gain: must be in [0, 2] (a fraction of the action bound), got " + flags.get("--baseline-limit-gain")));
    bc.limit_gain = *limit_gain;
    if (!(*speed > 0.0 && *speed <= 1.0))
      return fail("eval", invalidArgument("--baseline-speed: must be in (0, 1] (a fraction of the action bound), got " + flags.get("--baseline-speed")));
    bc.speed = *speed;
    bc.ramp_steps = *ramp;
    if (Status st = bc.validate(); !st.ok()) return fail("eval", st);
    auto evaluated = evaluateBaseline(DlsBaseline(bc), *model, EnvConfig{}, opt);
    if (!evaluated.ok()) return fail("eval", evaluated.status());
    rep = *evaluated;
    out = evalReportJson(rep);
    out["baseline"] = {{"controller", controller}, {"speed", bc.speed}, {"ramp_steps", bc.ramp_steps}, {"limit_gain", bc.limit_gain},
                       {"ramp_on", ramp_on}};
  } else {
    if (!flags.has("--policy")) return fail("eval", invalidArgument("--policy: required (or --baseline dls, or --table RUN_DIR ...)"));
    auto policy = loadPolicy(flags.get("--policy"), (*model)->fingerprint);
    if (!policy.ok()) return fail("eval", policy.status());
    auto evaluated = evaluatePolicy(*policy, *model, EnvConfig{}, opt);
    if (!evaluated.ok()) return fail("eval", evaluated.status());
    rep = *evaluated;
    out = evalReportJson(rep);
    out["policy"] = flags.get("--policy");
    out["policy_version"] = policy->meta().version;
    out["preset"] = policy->meta().preset;
    if (flags.has("--versus-base")) {
      // Its classical base on the very same trials, compared trial by trial (actor/paired_comparison.h).
      const DlsBaselineConfig bc = policyBaseConfig(policy->meta());
      auto base = evaluateBaseline(DlsBaseline(bc), *model, EnvConfig{}, opt);
      if (!base.ok()) return fail("eval", base.status().withContext("--versus-base"));
      json paired = json::object();
      for (size_t k = 0; k < rep.tolerances.size(); ++k) {
        const PairedComparison c = compareReports(rep, *base, rep.tolerances[k]);
        char key[16];
        std::snprintf(key, sizeof key, "%g", rep.tolerances[k]);
        paired[key] = {{"policy", c.rate_a}, {"base", c.rate_b}, {"diff", c.diff}, {"ci95", {c.ci_low, c.ci_high}},
                       {"only_policy", c.only_a}, {"only_base", c.only_b}, {"both", c.both}, {"mcnemar_p", c.p_value}};
        if (!flags.has("--json"))
          std::printf("at %g cm: policy %.1f%%, base %.1f%%, difference %+.1f points (95%% CI %+.1f to %+.1f; policy alone on %d trials, "
                      "base alone on %d; McNemar p = %.3g): %s\n",
                      100 * rep.tolerances[k], 100 * c.rate_a, 100 * c.rate_b, 100 * c.diff, 100 * c.ci_low, 100 * c.ci_high, c.only_a,
                      c.only_b, c.p_value,
                      c.aBetter() ? "the policy is better" : c.bBetter() ? "the base is better" : "no difference resolved");
      }
      out["versus_base"] = {{"base", {{"speed", bc.speed}, {"ramp_steps", bc.ramp_steps}, {"limit_gain", bc.limit_gain},
                                      {"ramp_on", bc.ramp_on_sum ? "sum" : "hand"}}}, {"paired", paired},
                            {"base_report", evalReportJson(*base)}};
      if (!flags.has("--json"))
        std::printf("mean return: policy %.2f, base %.2f (the reward training maximises, same trials)\n", rep.mean_return, base->mean_return);
    }
  }
  out["robot"] = (*model)->name;
  out["seed"] = opt.seed;
  if (flags.has("--trials-csv"))
    if (Status st = writeFileAtomically(flags.get("--trials-csv"), trialsCsv(rep)); !st.ok()) return fail("eval", st);
  if (flags.has("--out"))
    if (Status st = writeFileAtomically(flags.get("--out"), out.dump(2) + "\n"); !st.ok()) return fail("eval", st);
  if (flags.has("--json")) {
    std::printf("%s\n", out.dump().c_str());
  } else {
    std::printf("%d trials: success %.1f%% at 1 cm, %.1f%% at 2 cm, %.1f%% at 5 cm; mean final error %.4f m; stable steps %.4f; collision-free steps %.4f; mean return %.2f\n",
                rep.trials, 100 * rep.success_rate[0], 100 * rep.success_rate[1], 100 * rep.success_rate[2], rep.mean_final_error,
                rep.stable_fraction, rep.collision_free_fraction, rep.mean_return);
  }
  return kExitOk;
}

}  // namespace poise::cli
