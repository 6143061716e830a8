#include "deploy/guarded_http_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>

namespace poise::view {
namespace {

using Clock = std::chrono::steady_clock;

// The client's IP address, as the per-client count keys it (IPv4-mapped IPv6 as plain IPv4).
std::string peerAddress(int sock) {
  sockaddr_storage addr{};
  socklen_t len = sizeof addr;
  if (::getpeername(sock, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return "unknown";
  char text[INET6_ADDRSTRLEN] = {0};
  if (addr.ss_family == AF_INET) {
    ::inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(&addr)->sin_addr, text, sizeof text);
  } else if (addr.ss_family == AF_INET6) {
    ::inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6*>(&addr)->sin6_addr, text, sizeof text);
  }
  std::string out = text;
  if (out.rfind("::ffff:", 0) == 0 && out.find('.') != std::string::npos) out = out.substr(7);
  return out.empty() ? "unknown" : out;
}

std::string jsonResponse(int status, const char* reason, const std::string& message) {
  const std::string body = nlohmann::json{{"error", message}}.dump();
  return "HTTP/1.1 " + std::to_string(status) + " " + reason + "\r\nConnection: close\r\nContent-Type: application/json\r\n" +
         (status == 503 ? "Retry-After: 1\r\n" : "") + "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

// Sends FIN after what was written and takes what the client already sent, so that closing does
// not reset the connection before the client read the answer. Never blocks.
void closeGently(int sock) {
  ::shutdown(sock, SHUT_WR);
  char sink[4096];
  for (int i = 0; i < 16 && ::recv(sock, sink, sizeof sink, MSG_DONTWAIT) > 0; ++i) {
  }
  ::close(sock);
}

// Waits until `fd` is ready for `events`, the deadline passes (0) or the server stops (-1).
int waitFor(int fd, short events, int wake_fd, Clock::time_point deadline) {
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) return 0;
    pollfd p[2] = {{fd, events, 0}, {wake_fd, POLLIN, 0}};
    const int n = ::poll(p, 2, static_cast<int>(std::min<long long>(left, 1 << 30)));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 || (p[1].revents & POLLIN)) return -1;
    if (n > 0) return 1;  // ready, or hung up / error: the read or write that follows tells
  }
}

// One connection's stream for httplib's request parser and response writer, with one deadline per
// request for everything it reads and one per response for everything it writes. Buffered: the
// parser reads a byte at a time.
class DeadlineStream final : public httplib::Stream {
 public:
  DeadlineStream(int sock, int wake_fd, const ConnectionLimits& limits) : sock_(sock), wake_fd_(wake_fd), limits_(limits) {}

  // A request begins: its first byte is here (or buffered).
  void startRequest() {
    read_deadline_ = Clock::now() + limits_.request_timeout;
    in_head_ = true;
    head_bytes_ = 0;
    line_ends_ = 0;
    writing_ = false;
  }
  bool buffered() const { return pos_ < len_; }
  bool failed() const { return failed_; }

  bool is_readable() const override { return buffered() || (!failed_ && waitFor(sock_, POLLIN, wake_fd_, read_deadline_) > 0); }
  bool is_writable() const override { return !failed_ && waitFor(sock_, POLLOUT, wake_fd_, writeDeadline()) > 0; }

  ssize_t read(char* ptr, size_t size) override {
    if (failed_) return -1;
    // httplib grows a header line without bound; the body it reads against set_payload_max_length.
    if (in_head_ && head_bytes_ >= GuardedHttpServer::kMaxRequestHeadBytes)
      return fail(431, "Request Header Fields Too Large",
                  "request: more than " + std::to_string(GuardedHttpServer::kMaxRequestHeadBytes / 1024) + " KiB of line and headers");
    if (!buffered()) {
      const int ready = waitFor(sock_, POLLIN, wake_fd_, read_deadline_);
      if (ready == 0)
        return fail(408, "Request Timeout", "request: line, headers and body not complete within " +
                                                std::to_string(limits_.request_timeout.count()) + " ms of its first byte");
      if (ready < 0) return -1;
      const ssize_t n = ::recv(sock_, buf_, sizeof buf_, 0);
      if (n <= 0) return n;
      pos_ = 0;
      len_ = static_cast<size_t>(n);
    }
    const size_t k = std::min(size, len_ - pos_);
    std::memcpy(ptr, buf_ + pos_, k);
    pos_ += k;
    trackHead(ptr, k);
    return static_cast<ssize_t>(k);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (failed_) return -1;
    if (!writing_) {
      writing_ = true;
      write_deadline_ = Clock::now() + limits_.response_timeout;
    }
    if (waitFor(sock_, POLLOUT, wake_fd_, write_deadline_) <= 0) return -1;
    return ::send(sock_, ptr, size, MSG_NOSIGNAL);
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { endpoint(true, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { endpoint(false, ip, port); }
  socket_t socket() const override { return sock_; }

 private:
  Clock::time_point writeDeadline() const { return writing_ ? write_deadline_ : Clock::now() + limits_.response_timeout; }

  // Answers (when nothing of a response went out yet) and marks the stream dead: the parser's
  // own error answer that follows is not sent.
  ssize_t fail(int status, const char* reason, const std::string& message) {
    if (!writing_) {
      const std::string r = jsonResponse(status, reason, message);
      ::send(sock_, r.data(), r.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    }
    failed_ = true;
    return -1;
  }

  // Counts the bytes the parser took until the blank line that ends the head ("\r\n\r\n", or "\n\n").
  void trackHead(const char* p, size_t k) {
    for (size_t i = 0; i < k && in_head_; ++i) {
      ++head_bytes_;
      if (p[i] == '\n') {
        if (++line_ends_ == 2) in_head_ = false;
      } else if (p[i] != '\r') {
        line_ends_ = 0;
      }
    }
  }

  void endpoint(bool remote, std::string& ip, int& port) const {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    port = 0;
    const int rc = remote ? ::getpeername(sock_, reinterpret_cast<sockaddr*>(&addr), &len)
                          : ::getsockname(sock_, reinterpret_cast<sockaddr*>(&addr), &len);
    if (rc != 0) return;
    char text[INET6_ADDRSTRLEN] = {0};
    if (addr.ss_family == AF_INET) {
      const auto* a = reinterpret_cast<sockaddr_in*>(&addr);
      ::inet_ntop(AF_INET, &a->sin_addr, text, sizeof text);
      port = ntohs(a->sin_port);
    } else if (addr.ss_family == AF_INET6) {
      const auto* a = reinterpret_cast<sockaddr_in6*>(&addr);
      ::inet_ntop(AF_INET6, &a->sin6_addr, text, sizeof text);
      port = ntohs(a->sin6_port);
    }
    ip = text;
  }

  const int sock_, wake_fd_;
  const ConnectionLimits& limits_;
  char buf_[4096];
  size_t pos_ = 0, len_ = 0;
  bool in_head_ = true;
  size_t head_bytes_ = 0;
  int line_ends_ = 0;  // consecutive line ends seen in the head
  Clock::time_point read_deadline_, write_deadline_;
  bool writing_ = false, failed_ = false;
};

}  // namespace

GuardedHttpServer::GuardedHttpServer(const ConnectionLimits& limits) : limits_(limits), wake_fd_(::eventfd(0, EFD_CLOEXEC)) {
  const int threads = std::max(1, limits_.max_connections) + kSpareThreads;
  new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
}

GuardedHttpServer::~GuardedHttpServer() {
  stopAll();
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

int GuardedHttpServer::bindAndListen(const std::string& host, int port) {
  const int bound = port == 0 ? bind_to_any_port(host) : (bind_to_port(host, port) ? port : -1);
  if (bound <= 0) return -1;
  if (::listen(svr_sock_, kListenBacklog) != 0) return -1;  // a second listen() sets the backlog
  return bound;
}

void GuardedHttpServer::stopAll() {
  const uint64_t one = 1;
  if (wake_fd_ >= 0 && ::write(wake_fd_, &one, sizeof one) != sizeof one) {
    // Cannot fail for an eventfd short of overflow; the waits end at their deadlines anyway.
  }
  stop();
}

int GuardedHttpServer::openConnections() const {
  std::lock_guard<std::mutex> lock(mu_);
  return open_;
}

bool GuardedHttpServer::admit(const std::string& client, std::string* refusal) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = open_by_client_.find(client);
  const int mine = it == open_by_client_.end() ? 0 : it->second;
  if (mine >= limits_.max_per_client) {
    *refusal = "connections: " + client + " has " + std::to_string(mine) + " open, at most " + std::to_string(limits_.max_per_client) +
               " per client address; retry when one closes";
    return false;
  }
  if (open_ >= limits_.max_connections) {
    *refusal = "connections: " + std::to_string(open_) + " open, the most this server keeps for all clients together; retry when one closes";
    return false;
  }
  ++open_by_client_[client];
  ++open_;
  return true;
}

void GuardedHttpServer::release(const std::string& client) {
  std::lock_guard<std::mutex> lock(mu_);
  --open_;
  auto it = open_by_client_.find(client);
  if (it != open_by_client_.end() && --it->second <= 0) open_by_client_.erase(it);
}

bool GuardedHttpServer::process_and_close_socket(socket_t sock) {
  const std::string client = peerAddress(sock);
  std::string refusal;
  bool ret = false;
  if (admit(client, &refusal)) {
    ret = serve(sock);
    release(client);
  } else {
    const std::string r = jsonResponse(503, "Service Unavailable", refusal);
    ::send(sock, r.data(), r.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  }
  closeGently(sock);
  return ret;
}

// httplib's keep-alive loop (detail::process_server_socket, not exported by Debian's build) over
// DeadlineStream: one stream per connection, so bytes of a next request read ahead are kept.
bool GuardedHttpServer::serve(socket_t sock) {
  DeadlineStream strm(sock, wake_fd_, limits_);
  bool ret = false;
  for (size_t left = std::max<size_t>(keep_alive_max_count_, 1); left > 0 && svr_sock_ != INVALID_SOCKET; --left) {
    if (!strm.buffered() && waitFor(sock, POLLIN, wake_fd_, Clock::now() + limits_.idle_timeout) <= 0) break;
    strm.startRequest();
    bool connection_closed = false;
    ret = process_request(strm, left == 1, connection_closed, nullptr);
    if (!ret || connection_closed || strm.failed()) break;
  }
  return ret;
}

}  // namespace poise::view
