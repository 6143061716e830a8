// IkServerChild: poise-ik-server as a child process, for the tests and benchmarks that talk to a
// real server: posix_spawn with stdout on a pipe (the "listening on HOST:PORT" line gives the
// ephemeral port) and stderr to a log file.
//
// Contract:
// - start() returns once the server printed its address, or an error (with the log) when it
//   exited or stayed silent past the timeout (then it is killed and reaped).
// - stop(): SIGTERM, waits up to the timeout for the exit (pidfd + poll, no sleep loop), SIGKILL as
//   a last resort; returns the exit code, or -1 when it had to be killed or died of a signal. The
//   destructor stops a running child the same way, so no child outlives its owner.
// - Not thread-safe: one owner.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "common/process_wait.h"
#include "common/status.h"

extern char** environ;

namespace poise::ikrpc {

class IkServerChild {
 public:
  static Result<std::unique_ptr<IkServerChild>> start(const std::string& exe, const std::vector<std::string>& args,
                                                       const std::string& log_path,
                                                       std::chrono::milliseconds timeout = std::chrono::milliseconds(20000)) {
    std::unique_ptr<IkServerChild> c(new IkServerChild());
    c->log_path_ = log_path;
    int out[2];
    if (::pipe2(out, O_CLOEXEC) != 0) return Status(StatusCode::kInternal, std::string("pipe: ") + std::strerror(errno));
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(exe.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], 1);
    posix_spawn_file_actions_addopen(&fa, 2, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int rc = posix_spawn(&c->pid_, exe.c_str(), &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    if (rc != 0) {
      ::close(out[0]);
      c->pid_ = -1;
      return Status(StatusCode::kInternal, "posix_spawn " + exe + ": " + std::strerror(rc));
    }
    c->stdout_fd_ = out[0];
    // Read the first line with a deadline.
    const auto until = std::chrono::steady_clock::now() + timeout;
    std::string line;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now()).count();
      if (left <= 0) return Status(StatusCode::kDeadlineExceeded, exe + " printed no address within the timeout\n" + c->log());
      pollfd p{c->stdout_fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      char ch;
      const ssize_t n = ::read(c->stdout_fd_, &ch, 1);
      if (n <= 0) return Status(StatusCode::kUnavailable, exe + " exited before listening\n" + c->log());
      if (ch == '\n') break;
      line += ch;
    }
    const size_t colon = line.rfind(':');
    if (line.rfind("listening on ", 0) != 0 || colon == std::string::npos)
      return Status(StatusCode::kInternal, exe + ": unexpected first line '" + line + "'\n" + c->log());
    c->address_ = line.substr(13);
    c->port_ = std::atoi(line.c_str() + colon + 1);
    return c;
  }

  ~IkServerChild() {
    stop(std::chrono::milliseconds(5000));
    if (stdout_fd_ >= 0) ::close(stdout_fd_);
  }

  int port() const { return port_; }
  const std::string& address() const { return address_; }  // as printed, e.g. "127.0.0.1:41234"
  pid_t pid() const { return pid_; }
  bool running() {
    if (pid_ <= 0 || exited_) return false;
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      exited_ = true;
      status_ = st;
    }
    return !exited_;
  }

  int stop(std::chrono::milliseconds timeout) {
    if (pid_ <= 0) return -1;
    if (!exited_) {
      ::kill(pid_, SIGTERM);
      if (!waitExit(timeout)) {
        ::kill(pid_, SIGKILL);
        waitExit(std::chrono::milliseconds(5000));
        killed_ = true;
      }
    }
    if (killed_ || !WIFEXITED(status_)) return -1;
    return WEXITSTATUS(status_);
  }

  std::string log() const {
    std::ifstream in(log_path_);
    std::stringstream ss;
    ss << in.rdbuf();
    return "poise-ik-server log:\n" + ss.str();
  }

 private:
  IkServerChild() = default;
  bool waitExit(std::chrono::milliseconds timeout) {
    if (!exited_) exited_ = waitChildExit(pid_, timeout, &status_);
    return exited_;
  }

  std::string log_path_, address_;
  int port_ = 0;
  int stdout_fd_ = -1;
  pid_t pid_ = -1;
  bool exited_ = false, killed_ = false;
  int status_ = 0;
};

}  // namespace poise::ikrpc
