// RateLimiter (Reverb's SampleToInsertRatio): the ratio holds within its tolerance under any
// interleaving of greedy actors and a greedy learner, warm-up gates sampling, waits wake on the
// other side's progress, time out, and are cancelled; it never deadlocks.
#include "replay/rate_limiter.h"

#include <gtest/gtest.h>

#include <atomic>
#include <random>
#include <thread>

namespace poise {
namespace {

using std::chrono::milliseconds;

RateLimiterConfig cfg(int64_t min_size, double spi, double tol) {
  RateLimiterConfig c;
  c.min_size = min_size;
  c.samples_per_insert = spi;
  c.tolerance_inserts = tol;
  return c;
}

TEST(RateLimiter, OffMeansOnlyWarmupGatesSampling) {
  RateLimiter rl(cfg(100, 0, 1));
  EXPECT_FALSE(rl.canSample(1));
  rl.inserted(99);
  EXPECT_FALSE(rl.canSample(1));
  rl.inserted(1);
  EXPECT_TRUE(rl.canSample(256));
  rl.sampled(1 << 30);
  EXPECT_TRUE(rl.canSample(256));
  EXPECT_TRUE(rl.canInsert());
}

TEST(RateLimiter, RatioHoldsWithinToleranceUnderRandomInterleavings) {
  const int64_t min_size = 500, batch = 64, insert_chunk = 32;
  const double spi = 8.0, tol = 300;
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    RateLimiter rl(cfg(min_size, spi, tol));
    std::bernoulli_distribution actor_turn(trial % 2 ? 0.9 : 0.1);  // fast actors, then a fast learner
    for (int k = 0; k < 20000; ++k) {
      if (actor_turn(rng)) {
        if (rl.canInsert()) rl.inserted(insert_chunk);
      } else if (rl.canSample(batch)) {
        rl.sampled(batch);
      }
      const RateLimiterStats s = rl.stats();
      if (static_cast<int64_t>(s.inserted) < min_size) {
        EXPECT_EQ(s.sampled, 0u);
        continue;
      }
      // Samples track (inserted - min_size) * spi: never more than tol inserts' worth behind
      // (plus one insert chunk of overshoot), never more than tol ahead (plus one batch).
      const double expected = (static_cast<double>(s.inserted) - min_size) * spi;
      const double lag = expected - static_cast<double>(s.sampled);
      EXPECT_LE(lag, tol * spi + insert_chunk * spi) << "trial " << trial << " step " << k;
      EXPECT_GE(lag, -tol * spi - batch) << "trial " << trial << " step " << k;
    }
    // Both sides made progress in proportion.
    const RateLimiterStats s = rl.stats();
    EXPECT_GT(s.sampled, 0u);
    EXPECT_NEAR(static_cast<double>(s.sampled) / ((static_cast<double>(s.inserted) - min_size) * spi), 1.0, 0.1);
  }
}

TEST(RateLimiter, NeverDeadlocksWithBatchesLargerThanTheTolerance) {
  RateLimiter rl(cfg(10, 1.0, 1));
  rl.inserted(10);
  for (int k = 0; k < 1000; ++k) {
    const bool ins = rl.canInsert(), smp = rl.canSample(256);
    ASSERT_TRUE(ins || smp) << "step " << k;
    if (smp) rl.sampled(256);
    else rl.inserted(16);
  }
}

TEST(RateLimiter, SampleWaitWakesOnInsertAndTimesOut) {
  RateLimiter rl(cfg(100, 1.0, 10));
  const auto t0 = std::chrono::steady_clock::now();
  const Status timed_out = rl.awaitSample(10, milliseconds(50));
  EXPECT_EQ(timed_out.code(), StatusCode::kDeadlineExceeded);
  EXPECT_NE(timed_out.message().find("rate.min_size"), std::string::npos) << timed_out.message();
  EXPECT_GE(std::chrono::steady_clock::now() - t0, milliseconds(45));

  std::atomic<bool> woke{false};
  std::thread sampler([&] {
    EXPECT_TRUE(rl.awaitSample(10, milliseconds(10000)).ok());
    woke = true;
  });
  std::this_thread::sleep_for(milliseconds(30));
  EXPECT_FALSE(woke.load());
  rl.inserted(100);
  sampler.join();
  EXPECT_TRUE(woke.load());
  EXPECT_EQ(rl.stats().sample_timeouts, 1u);
}

TEST(RateLimiter, InsertWaitWakesOnSampleAndCancelWakesEveryone) {
  RateLimiter rl(cfg(10, 1.0, 5));
  rl.inserted(10);
  rl.inserted(6);  // 6 inserts ahead of the samples: past the tolerance of 5
  EXPECT_FALSE(rl.canInsert());
  std::thread inserter([&] { EXPECT_TRUE(rl.awaitInsert(milliseconds(10000)).ok()); });
  std::this_thread::sleep_for(milliseconds(20));
  rl.sampled(4);
  inserter.join();

  rl.inserted(100);
  std::thread blocked([&] { EXPECT_EQ(rl.awaitInsert(milliseconds(10000)).code(), StatusCode::kCancelled); });
  std::this_thread::sleep_for(milliseconds(20));
  rl.cancel();
  blocked.join();
  EXPECT_EQ(rl.awaitSample(1, milliseconds(1000)).code(), StatusCode::kCancelled);
}

TEST(RateLimiter, RestoreContinuesTheRatio) {
  RateLimiter rl(cfg(10, 2.0, 5));
  rl.restore(1000, 1980);
  // diff = 1000 * 2 - 1980 = 20; the floor is min_size * 2 - tolerance * 2 = 10.
  EXPECT_TRUE(rl.canSample(10));
  EXPECT_FALSE(rl.canSample(11));
}

TEST(RateLimiter, ConfigErrorsNameTheField) {
  EXPECT_NE(cfg(0, 1, 1).validate().message().find("rate.min_size"), std::string::npos);
  EXPECT_NE(cfg(1, 1, 0).validate().message().find("rate.tolerance_inserts"), std::string::npos);
  EXPECT_NE(cfg(1, std::nan(""), 1).validate().message().find("rate.samples_per_insert"), std::string::npos);
  EXPECT_TRUE(cfg(1, 0, 0).validate().ok());
}

}  // namespace
}  // namespace poise
