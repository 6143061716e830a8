// Decaying Gaussian exploration noise (paper section III.D): action + N(0, sigma(t)^2) per joint,
// sigma(t) = sigma_min + (sigma_start - sigma_min) * exp(-t / decay_steps), in units of the action
// bound, t = the actor's environment steps. One per actor thread; not thread-safe.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "common/config.h"
#include "common/rng.h"

namespace poise {

struct NoiseConfig {
  double sigma_start = 0.3;
  double sigma_min = 0.05;
  double decay_steps = 200000;

  void bind(ConfigBinder& b, const std::string& p = "noise.") {
    b.bind(p + "sigma_start", &sigma_start);
    b.bind(p + "sigma_min", &sigma_min);
    b.bind(p + "decay_steps", &decay_steps);
  }
  Status validate() const {
    if (!(sigma_start >= 0 && sigma_min >= 0 && decay_steps > 0)) return invalidArgument("noise: sigma_start, sigma_min >= 0 and decay_steps > 0");
    return Status::Ok();
  }
};

class GaussianExploration {
 public:
  GaussianExploration(NoiseConfig config, uint64_t seed) : config_(config), rng_(seed) {}
  double sigma(double t) const {
    return config_.sigma_min + (config_.sigma_start - config_.sigma_min) * std::exp(-t / config_.decay_steps);
  }
  // Adds noise at time t and clips to +-bound.
  void perturb(Eigen::Ref<Eigen::VectorXd> action, double bound, double t) {
    const double s = sigma(t) * bound;
    for (int i = 0; i < action.size(); ++i) action[i] = std::clamp(action[i] + s * rng_.normal(), -bound, bound);
  }
  Rng& rng() { return rng_; }

 private:
  NoiseConfig config_;
  Rng rng_;
};

}  // namespace poise
