// PairedComparison: two controllers scored on the same trials (same starts, same goals), success
// or not per trial, compared pair by pair: the difference of their success rates with a 95%
// confidence interval and McNemar's exact test on the trials where they disagree. Pairing removes
// the trials' own difficulty from the comparison, so it resolves differences that two separate
// rates' intervals cannot.
//
// Contract:
// - comparePaired(a, b): a[i] and b[i] are trial i's outcomes; sizes must match and be > 0
//   (invariant). diff = rate(a) - rate(b); the interval is the paired Wald interval (Agresti &
//   Min's +0.5 adjustment on the discordant counts, so it stays sensible when one count is 0);
//   p_value is two-sided exact McNemar (binomial over the discordant trials, p = 1/2).
// - Pure, no I/O, thread-safe.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <vector>

namespace poise {

struct PairedComparison {
  int trials = 0;
  int only_a = 0, only_b = 0, both = 0;  // trials only a / only b / both succeeded on
  double rate_a = 0.0, rate_b = 0.0;
  double diff = 0.0, ci_low = 0.0, ci_high = 0.0;  // rate_a - rate_b and its 95% interval
  double p_value = 1.0;
  bool aBetter() const { return ci_low > 0.0; }    // the interval excludes no difference
  bool bBetter() const { return ci_high < 0.0; }
};

inline PairedComparison comparePaired(const std::vector<bool>& a, const std::vector<bool>& b) {
  if (a.size() != b.size() || a.empty()) std::abort();  // invariant: the same, non-empty trial list
  PairedComparison c;
  c.trials = static_cast<int>(a.size());
  int sa = 0, sb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sa += a[i], sb += b[i];
    c.only_a += a[i] && !b[i];
    c.only_b += !a[i] && b[i];
    c.both += a[i] && b[i];
  }
  const double n = c.trials;
  c.rate_a = sa / n, c.rate_b = sb / n, c.diff = c.rate_a - c.rate_b;
  // Agresti-Min: add 0.5 to each cell of the 2x2 table (n + 2 trials in all).
  const double b1 = c.only_a + 0.5, c1 = c.only_b + 0.5, n1 = n + 2.0;
  const double d1 = (b1 - c1) / n1;
  const double se = std::sqrt(std::max(0.0, (b1 + c1) - (b1 - c1) * (b1 - c1) / n1)) / n1;
  c.ci_low = d1 - 1.959964 * se, c.ci_high = d1 + 1.959964 * se;
  // Exact McNemar: P(X <= min(b, c)) * 2 for X ~ Binomial(b + c, 1/2), summed in logs.
  const int m = c.only_a + c.only_b, k = std::min(c.only_a, c.only_b);
  if (m > 0) {
    double tail = 0.0;
    for (int i = 0; i <= k; ++i)
      tail += std::exp(std::lgamma(m + 1.0) - std::lgamma(i + 1.0) - std::lgamma(m - i + 1.0) - m * std::log(2.0));
    c.p_value = std::min(1.0, 2.0 * tail);
  }
  return c;
}

}  // namespace poise
