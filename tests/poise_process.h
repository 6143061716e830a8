// PoiseProcess: the `poise` command (POISE_BIN_DIR/poise) as a real child process for end-to-end
// tests, stdout and stderr to a log file; waitExit polls a pidfd with a timeout; a child still
// running when the object goes is killed (SIGKILL) and reaped, so a failed test leaves nothing.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

extern char** environ;

namespace poise::test {

struct PoiseProcess {
  pid_t pid = -1;
  int status = 0;
  bool exited = false;
  PoiseProcess(const std::vector<std::string>& args, const std::string& log) {
    const std::string exe = std::string(POISE_BIN_DIR) + "/poise";
    std::vector<char*> argv{const_cast<char*>(exe.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv.data(), environ) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  PoiseProcess(const PoiseProcess&) = delete;
  PoiseProcess& operator=(const PoiseProcess&) = delete;
  bool waitExit(std::chrono::milliseconds timeout) {
    if (exited || pid <= 0) return exited;
    const int fd = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
    if (fd >= 0) {
      pollfd p{fd, POLLIN, 0};
      ::poll(&p, 1, static_cast<int>(timeout.count()));
      ::close(fd);
    }
    if (::waitpid(pid, &status, fd >= 0 ? WNOHANG : 0) == pid) exited = true;
    return exited;
  }
  bool exitedWith(int code) const { return exited && WIFEXITED(status) && WEXITSTATUS(status) == code; }
  ~PoiseProcess() {
    if (pid > 0 && !exited) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

inline std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace poise::test
