#include "common/shutdown_signal.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace poise {
namespace {

// Process-wide by nature: a signal handler can only reach static state.
int g_pipe[2] = {-1, -1};
volatile std::sig_atomic_t g_signal = 0;
std::atomic<bool> g_installed{false};

extern "C" void onShutdownSignal(int sig) {
  if (g_signal == 0) g_signal = sig;
  const int saved = errno;
  const char byte = 1;
  [[maybe_unused]] ssize_t n = ::write(g_pipe[1], &byte, 1);
  errno = saved;
}

}  // namespace

Result<std::unique_ptr<ShutdownSignal>> ShutdownSignal::create() {
  bool expected = false;
  if (!g_installed.compare_exchange_strong(expected, true))
    return Status(StatusCode::kFailedPrecondition, "ShutdownSignal: already installed in this process");
  if (::pipe(g_pipe) != 0) {
    g_installed = false;
    return Status(StatusCode::kInternal, std::string("ShutdownSignal: pipe: ") + std::strerror(errno));
  }
  for (int fd : g_pipe) {
    ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
    ::fcntl(fd, F_SETFD, FD_CLOEXEC);
  }
  std::unique_ptr<ShutdownSignal> s(new ShutdownSignal());
  struct sigaction sa {};
  sa.sa_handler = onShutdownSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  ::sigaction(SIGINT, &sa, &s->old_int_);
  ::sigaction(SIGTERM, &sa, &s->old_term_);
  struct sigaction ign {};
  ign.sa_handler = SIG_IGN;
  sigemptyset(&ign.sa_mask);
  ::sigaction(SIGPIPE, &ign, &s->old_pipe_);
  return s;
}

ShutdownSignal::~ShutdownSignal() {
  ::sigaction(SIGINT, &old_int_, nullptr);
  ::sigaction(SIGTERM, &old_term_, nullptr);
  ::sigaction(SIGPIPE, &old_pipe_, nullptr);
  ::close(g_pipe[0]);
  ::close(g_pipe[1]);
  g_pipe[0] = g_pipe[1] = -1;
  g_installed = false;
}

bool ShutdownSignal::wait(std::chrono::milliseconds timeout) {
  if (requested()) return true;
  pollfd p{g_pipe[0], POLLIN, 0};
  const int rc = ::poll(&p, 1, static_cast<int>(timeout.count()));
  if (rc > 0) {
    char buf[16];
    while (::read(g_pipe[0], buf, sizeof buf) > 0) {
    }
  }
  return requested();
}

bool ShutdownSignal::requested() const { return g_signal != 0; }
int ShutdownSignal::signalNumber() const { return g_signal; }

}  // namespace poise
