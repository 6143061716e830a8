// runEvery: the periodic loop of the service processes' stats threads. Calls `tick` at once and
// then every `period_s` seconds until `stopping` turns true; waits on `wake` (with `mutex`), so a
// stop() that sets `stopping` under `mutex` and notifies `wake` ends it at once. A late tick does
// not bunch up: the next one comes a full period after it. `tick` runs without `mutex` held.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>

namespace poise {

template <typename Tick>
void runEvery(std::mutex& mutex, std::condition_variable& wake, const std::atomic<bool>& stopping, double period_s, Tick&& tick) {
  using Clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(period_s));
  auto next = Clock::now();
  std::unique_lock<std::mutex> lock(mutex);
  while (!stopping.load()) {
    if (wake.wait_until(lock, next, [&] { return stopping.load(); })) break;
    lock.unlock();
    tick();
    next += period;
    if (next < Clock::now()) next = Clock::now() + period;
    lock.lock();
  }
}

}  // namespace poise
