// ChildProcess: one of the project's executables (POISE_BIN_DIR/<name>) as a real child process
// for end-to-end tests: posix_spawn with stdout and stderr to a log file; waitExit polls a pidfd
// with a timeout (common/process_wait.h); a child still running when the object goes is killed (SIGKILL)
// and reaped, so a failed test leaves no process behind.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "common/process_wait.h"

extern char** environ;

namespace poise::test {

inline std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class ChildProcess {
 public:
  ChildProcess(const std::string& name, const std::vector<std::string>& args, const std::string& log_path)
      : name_(name), log_(log_path) {
    const std::string exe = std::string(POISE_BIN_DIR) + "/" + name;
    std::vector<char*> argv{const_cast<char*>(exe.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    const int rc = posix_spawn(&pid_, exe.c_str(), &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) {
      ADD_FAILURE() << "posix_spawn " << exe << ": " << std::strerror(rc);
      pid_ = -1;
    }
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess() {
    if (running()) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }

  bool running() const { return pid_ > 0 && !exited_; }
  pid_t pid() const { return pid_; }
  void signal(int sig) {
    if (running()) ::kill(pid_, sig);
  }
  // True once it has exited (then status() holds its wait status).
  bool waitExit(std::chrono::milliseconds timeout) {
    if (running()) exited_ = waitChildExit(pid_, timeout, &status_);
    return exited_;
  }
  int status() const { return status_; }
  bool exitedWith(int code) const { return exited_ && WIFEXITED(status_) && WEXITSTATUS(status_) == code; }
  // SIGTERM, then wait; SIGKILL as a last resort (a test failure). Returns the exit code or -1.
  int stop(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000)) {
    signal(SIGTERM);
    if (!waitExit(timeout)) {
      ADD_FAILURE() << name_ << " (pid " << pid_ << ") did not exit within " << timeout.count() << " ms of SIGTERM; SIGKILL\n" << log();
      ::kill(pid_, SIGKILL);
      waitExit(std::chrono::milliseconds(5000));
      return -1;
    }
    return WIFEXITED(status_) ? WEXITSTATUS(status_) : -1;
  }
  std::string log() const { return name_ + " log:\n" + slurp(log_); }

 private:
  std::string name_, log_;
  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = 0;
};

}  // namespace poise::test
