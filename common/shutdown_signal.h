// ShutdownSignal: turns SIGINT and SIGTERM into an event a thread can wait for with a timeout
// (self-pipe: the handler only writes one byte, which is async-signal-safe). Also ignores SIGPIPE.
//
// Contract: at most one instance per process (create() fails with kFailedPrecondition otherwise);
// the destructor restores the previous handlers. wait() may be called from any one thread;
// requested() from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <csignal>
#include <memory>

#include "common/status.h"

namespace poise {

class ShutdownSignal {
 public:
  static Result<std::unique_ptr<ShutdownSignal>> create();
  ~ShutdownSignal();
  ShutdownSignal(const ShutdownSignal&) = delete;
  ShutdownSignal& operator=(const ShutdownSignal&) = delete;

  // Blocks up to `timeout`; true once SIGINT or SIGTERM has arrived (then at once on every call).
  bool wait(std::chrono::milliseconds timeout);
  bool requested() const;
  // The signal number that arrived first (0 if none).
  int signalNumber() const;

 private:
  ShutdownSignal() = default;
  struct sigaction old_int_{}, old_term_{}, old_pipe_{};
};

}  // namespace poise
