#include "actor/best_policy.h"

#include <cmath>
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "common/atomic_file.h"

namespace poise {
namespace {

int toleranceIndex(const std::vector<double>& tolerances, double tolerance) {
  for (size_t i = 0; i < tolerances.size(); ++i)
    if (std::abs(tolerances[i] - tolerance) < 1e-12) return static_cast<int>(i);
  return -1;
}

}  // namespace

Result<BestPolicyRecord> BestPolicyRecord::open(const std::string& out_dir, double tolerance, bool resuming) {
  BestPolicyRecord record;
  record.out_dir_ = out_dir;
  record.tolerance_ = tolerance;
  if (!resuming || !std::filesystem::exists(record.recordPath())) return record;

  const std::string path = record.recordPath();
  auto text = readWholeFile(path);
  if (!text.ok()) return text.status();
  const nlohmann::json j = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return dataLoss(path + ": not a JSON object");
  for (const char* field : {"env_steps", "tolerance", "success", "mean_final_error", "policy_fnv1a64"})
    if (!j.contains(field) || !j[field].is_number()) return dataLoss(path + ": field '" + field + "' missing or not a number");
  if (std::abs(j["tolerance"].get<double>() - tolerance) > 1e-12)
    return invalidArgument(path + ": field 'tolerance' is " + std::to_string(j["tolerance"].get<double>()) +
                           ", but train.best_tolerance is " + std::to_string(tolerance) + "; resume with the same value or move the record away");
  record.env_steps_ = j["env_steps"].get<int64_t>();
  record.success_ = j["success"].get<double>();
  record.mean_final_error_ = j["mean_final_error"].get<double>();
  if (record.env_steps_ < 0) return dataLoss(path + ": field 'env_steps' is negative");

  auto policy_bytes = readWholeFile(record.policyPath());
  const uint64_t expected = j["policy_fnv1a64"].get<uint64_t>();
  if (!policy_bytes.ok() || fnv1a64(policy_bytes->data(), policy_bytes->size()) != expected)
    std::fprintf(stderr, "warning: %s does not match %s (a write was interrupted); the record's score stays the bar\n",
                 record.policyPath().c_str(), path.c_str());
  return record;
}

Result<bool> BestPolicyRecord::offer(const Policy& policy, const EvalReport& report, int64_t env_steps, uint64_t updates) {
  const int k = toleranceIndex(report.tolerances, tolerance_);
  if (k < 0 || k >= static_cast<int>(report.success_rate.size()))
    return invalidArgument("train.best_tolerance: " + std::to_string(tolerance_) + " is not one of the evaluation's tolerances");
  const double success = report.success_rate[k];
  const bool better = empty() || success > success_ || (success == success_ && report.mean_final_error < mean_final_error_);
  if (!better) return false;

  const std::vector<uint8_t> bytes = encodePolicy(policy);
  POISE_RETURN_IF_ERROR(writeFileAtomically(policyPath(), std::string(bytes.begin(), bytes.end())));
  nlohmann::json j = {{"env_steps", env_steps},
                      {"updates", updates},
                      {"tolerance", tolerance_},
                      {"success", success},
                      {"mean_final_error", report.mean_final_error},
                      {"stable_fraction", report.stable_fraction},
                      {"trials", report.trials},
                      {"shield", report.shield},
                      {"policy_fnv1a64", fnv1a64(bytes.data(), bytes.size())}};
  for (size_t i = 0; i < report.tolerances.size() && i < report.success_rate.size(); ++i) {
    char key[32];
    std::snprintf(key, sizeof key, "success_%.2f", report.tolerances[i]);
    j[key] = report.success_rate[i];
  }
  POISE_RETURN_IF_ERROR(writeFileAtomically(recordPath(), j.dump(2) + "\n"));
  env_steps_ = env_steps;
  success_ = success;
  mean_final_error_ = report.mean_final_error;
  return true;
}

}  // namespace poise
