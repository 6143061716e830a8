// PairedComparison (actor/paired_comparison.h): the paired difference of two success rates on the
// same trials, its 95% interval and McNemar's exact p. Properties: identical outcomes give no
// difference and p = 1; swapping the controllers negates the difference and mirrors the interval;
// the interval covers the difference; a consistent edge on many discordant trials is resolved
// while the same rates on few discordant trials are not; p matches a hand-computed binomial tail;
// and `poise eval --versus-base` on the shipped residual policy reports its base's own rate.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "actor/paired_comparison.h"

namespace poise {
namespace {

std::vector<bool> pattern(int n, int every) {
  std::vector<bool> v(n);
  for (int i = 0; i < n; ++i) v[i] = i % every != 0;
  return v;
}

TEST(PairedComparison, IdenticalOutcomesShowNoDifference) {
  const auto a = pattern(300, 4);
  const PairedComparison c = comparePaired(a, a);
  EXPECT_EQ(c.only_a + c.only_b, 0);
  EXPECT_DOUBLE_EQ(c.diff, 0.0);
  EXPECT_LT(c.ci_low, 0.0);
  EXPECT_GT(c.ci_high, 0.0);
  EXPECT_DOUBLE_EQ(c.p_value, 1.0);
  EXPECT_FALSE(c.aBetter() || c.bBetter());
}

TEST(PairedComparison, SwappingNegatesAndIntervalCoversTheDifference) {
  std::vector<bool> a = pattern(1000, 5), b = pattern(1000, 3);  // 80% against 66.6%
  const PairedComparison ab = comparePaired(a, b), ba = comparePaired(b, a);
  EXPECT_NEAR(ab.diff, -ba.diff, 1e-12);
  EXPECT_NEAR(ab.ci_low, -ba.ci_high, 1e-12);
  EXPECT_NEAR(ab.p_value, ba.p_value, 1e-12);
  EXPECT_LE(ab.ci_low, ab.diff);
  EXPECT_GE(ab.ci_high, ab.diff);
  EXPECT_TRUE(ab.aBetter());
  EXPECT_TRUE(ba.bBetter());
}

TEST(PairedComparison, PairingResolvesAConsistentEdgeButNotNoise) {
  // Both at ~95% vs 94%: in the first, a wins the only 10 discordant trials (a strict
  // improvement); in the second, the same rates come from 60 vs 50 discordant trials.
  const int n = 1000;
  std::vector<bool> base(n, true), strict(n, true), noisy_a(n, true), noisy_b(n, true);
  for (int i = 0; i < 60; ++i) base[i] = false;
  strict = base;
  for (int i = 0; i < 10; ++i) strict[i] = true;
  for (int i = 0; i < 50; ++i) noisy_a[i] = false;            // a fails on 0..49
  for (int i = 50; i < 110; ++i) noisy_b[i] = false;          // b fails on 50..109
  const PairedComparison s = comparePaired(strict, base), q = comparePaired(noisy_a, noisy_b);
  EXPECT_NEAR(s.diff, 0.01, 1e-12);
  EXPECT_NEAR(q.diff, 0.01, 1e-12);
  EXPECT_TRUE(s.aBetter()) << s.ci_low;
  EXPECT_FALSE(q.aBetter()) << q.ci_low;
  EXPECT_LT(s.p_value, 0.01);
  EXPECT_GT(q.p_value, 0.3);
}

TEST(PairedComparison, ExactMcNemarMatchesTheBinomialTail) {
  // 7 discordant trials, 1 for b: p = 2 * (C(7,0) + C(7,1)) / 2^7 = 16 / 128.
  std::vector<bool> a(20, true), b(20, true);
  for (int i = 0; i < 6; ++i) b[i] = false;
  a[10] = false;
  const PairedComparison c = comparePaired(a, b);
  EXPECT_EQ(c.only_a, 6);
  EXPECT_EQ(c.only_b, 1);
  EXPECT_NEAR(c.p_value, 16.0 / 128.0, 1e-12);
}

TEST(PairedComparison, EvalVersusBaseOnTheShippedResidual) {
  const std::string cmd = std::string(POISE_BIN_DIR) + "/poise eval --policy " + POISE_MODELS_DIR +
                          "/poise_fast_residual_policy.bin --trials 100 --seed 7 --versus-base 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[4096];
  while (size_t k = fread(buf, 1, sizeof buf, p)) out.append(buf, k);
  ASSERT_EQ(WEXITSTATUS(pclose(p)), 0) << out;
  for (const char* needle : {"at 1 cm: policy", "at 2 cm: policy", "95% CI", "McNemar p"})
    EXPECT_NE(out.find(needle), std::string::npos) << out;
}

}  // namespace
}  // namespace poise
