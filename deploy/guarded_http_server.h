// GuardedHttpServer: cpp-httplib's Server (Debian's libcpp-httplib 0.11) with what it lacks
// against slow or many clients, for `poise view` (deploy/view_server.h). httplib runs every
// connection on one thread of a fixed pool and renews its read timeout at every byte, so a few
// clients trickling header bytes hold every thread and good requests wait forever.
//
// Contract:
// - Connections: at most `max_per_client` open at once from one client IP address and
//   `max_connections` from all. A connection over either is answered 503 with {"error": ...}
//   naming the limit, and closed, before any of its bytes is read. The thread pool has
//   max_connections + kSpareThreads threads, so a refusal, or an admitted connection, never waits
//   for a thread that a slow client holds.
// - One deadline per request: its line, headers and body must arrive within `request_timeout` of
//   its first byte (each byte does not renew it), and at most kMaxRequestHeadBytes of line and
//   headers (body: set_payload_max_length()); else 408 (or 431) and the connection is closed. A
//   kept-alive connection waits `idle_timeout` for its next request's first byte; one whole
//   response must be written within `response_timeout`.
// - Handlers, routes and mounts are httplib's own (the base class); this replaces only how a
//   connection is read and written (process_and_close_socket, over DeadlineStream).
// - stop(): wakes every connection wait at once (no wait runs out its deadline), then httplib's
//   stop(), which joins the pool. Thread-safe as httplib::Server is; the counts are under a mutex.
#pragma once

#include <httplib.h>

#include <chrono>
#include <map>
#include <mutex>
#include <string>

namespace poise::view {

struct ConnectionLimits {
  int max_connections = 64;
  int max_per_client = 16;
  std::chrono::milliseconds request_timeout{10000};
  std::chrono::milliseconds idle_timeout{5000};
  std::chrono::milliseconds response_timeout{60000};
};

class GuardedHttpServer final : public httplib::Server {
 public:
  static constexpr int kSpareThreads = 4;
  static constexpr size_t kMaxRequestHeadBytes = 64 * 1024;
  static constexpr int kListenBacklog = 256;

  explicit GuardedHttpServer(const ConnectionLimits& limits);
  ~GuardedHttpServer() override;
  GuardedHttpServer(const GuardedHttpServer&) = delete;
  GuardedHttpServer& operator=(const GuardedHttpServer&) = delete;

  // bind_to_port (port > 0) or bind_to_any_port (port 0), then a listen backlog of kListenBacklog
  // (Debian's build listens with 5: a burst of connections has its SYNs dropped and retried
  // 1-3 s later). Returns the port, or -1 when it cannot bind.
  int bindAndListen(const std::string& host, int port);
  void stopAll();
  // Connections open now (admitted, not yet closed), for tests and stats.
  int openConnections() const;

 private:
  bool process_and_close_socket(socket_t sock) override;
  bool serve(socket_t sock);
  // Counts the connection in, or says which limit refuses it.
  bool admit(const std::string& client, std::string* refusal);
  void release(const std::string& client);

  const ConnectionLimits limits_;
  int wake_fd_ = -1;  // eventfd, readable once stopAll() ran: every wait polls it beside its socket
  mutable std::mutex mu_;
  std::map<std::string, int> open_by_client_;  // under mu_
  int open_ = 0;                               // under mu_
};

}  // namespace poise::view
