// waitChildExit: waits up to `timeout` for a child process to exit, without a sleep loop (a pidfd
// polled for readability; plain blocking waitpid where pidfd_open is unavailable), and reaps it.
// Returns true and its wait status in *status once it has exited; false while it still runs.
// For the code that starts real processes: the IK server's child handle, the tests' children.
#pragma once

#include <poll.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>

namespace poise {

inline bool waitChildExit(pid_t pid, std::chrono::milliseconds timeout, int* status) {
  const int fd = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  if (fd >= 0) {
    pollfd p{fd, POLLIN, 0};
    ::poll(&p, 1, static_cast<int>(timeout.count()));
    ::close(fd);
  }
  int st = 0;
  if (::waitpid(pid, &st, fd >= 0 ? WNOHANG : 0) != pid) return false;
  *status = st;
  return true;
}

}  // namespace poise
