// The JSON form of an evaluation report (poise eval --json / --out, poise learn's summary): one
// definition, so both commands write the same keys.
#pragma once

#include <cstdio>
#include <nlohmann/json.hpp>

#include "actor/evaluation.h"

namespace poise::cli {

inline nlohmann::json evalReportJson(const EvalReport& r) {
  nlohmann::json sr = nlohmann::json::object();
  for (size_t k = 0; k < r.tolerances.size(); ++k) {
    char key[16];
    std::snprintf(key, sizeof key, "%.2f", r.tolerances[k]);
    sr[key] = r.success_rate[k];
  }
  return {{"trials", r.trials},
          {"success_rate", sr},
          {"mean_final_error_m", r.mean_final_error},
          {"median_final_error_m", r.median_final_error},
          {"stable_fraction", r.stable_fraction},
          {"collision_free_fraction", r.collision_free_fraction},
          {"successful_stable_fraction", r.successful_stable_fraction},
          {"near_goal_stable_fraction", r.near_goal_stable_fraction},
          {"unsafe_trial_fraction", r.unsafe_trial_fraction},
          {"mean_steps", r.mean_steps},
          {"mean_return", r.mean_return},
          {"shield", r.shield},
          {"shield_intervention_fraction", r.shield_intervention_fraction}};
}

}  // namespace poise::cli
