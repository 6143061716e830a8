// netdelay: holds every packet of one NFQUEUE queue for a fixed time, then accepts it, in arrival
// order: a user-space stand-in for netem's delay, which this kernel does not have. For the latency
// benchmark (bench/bench_latency.sh), run inside a network namespace next to a rule such as
//   iptables -A INPUT -i eth0 -j NFQUEUE --queue-num 1 --queue-bypass
// (with --queue-bypass packets pass undelayed whenever no netdelay holds the queue). Delay what a
// host receives, not what it sends: a packet held on OUTPUT still counts against its sender's
// socket buffer, so a sender of large samples blocks as no real link would make it.
//
// usage: netdelay QUEUE DELAY_MS
// Runs until SIGINT / SIGTERM, then accepts what it still holds and prints one line of counts
// (packets delayed, most held at once, kernel drops reported as ENOBUFS). Only packet metadata
// is copied to user space. Single-threaded: one poll() loop receives and releases.
// glibc's <arpa/inet.h> before the kernel's <linux/netfilter.h>: the other order redefines in_addr.
#include <arpa/inet.h>
#include <libnetfilter_queue/libnetfilter_queue.h>
#include <linux/netfilter.h>
#include <poll.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <string>

namespace {

using Clock = std::chrono::steady_clock;

volatile std::sig_atomic_t g_stop = 0;
void onSignal(int) { g_stop = 1; }

struct Held {
  uint32_t id;
  Clock::time_point due;
};

struct State {
  std::deque<Held> held;
  Clock::duration delay{};
  uint64_t delayed = 0;
  size_t most_held = 0;
};

int onPacket(nfq_q_handle*, nfgenmsg*, nfq_data* data, void* user) {
  auto* s = static_cast<State*>(user);
  const nfqnl_msg_packet_hdr* header = nfq_get_msg_packet_hdr(data);
  if (header == nullptr) return 0;
  s->held.push_back({ntohl(header->packet_id), Clock::now() + s->delay});
  s->most_held = std::max(s->most_held, s->held.size());
  ++s->delayed;
  return 0;
}

// Accepts every held packet that is due (all of them with `all`).
void release(nfq_q_handle* queue, State& s, bool all) {
  const auto now = Clock::now();
  while (!s.held.empty() && (all || s.held.front().due <= now)) {
    nfq_set_verdict(queue, s.held.front().id, NF_ACCEPT, 0, nullptr);
    s.held.pop_front();
  }
}

int fail(const std::string& what) {
  std::fprintf(stderr, "netdelay: %s: %s\n", what.c_str(), std::strerror(errno));
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: netdelay QUEUE DELAY_MS\n");
    return 2;
  }
  char* end = nullptr;
  const long queue_num = std::strtol(argv[1], &end, 10);
  if (*end != '\0' || queue_num < 0 || queue_num > 65535) {
    std::fprintf(stderr, "netdelay: QUEUE: expected 0..65535, got '%s'\n", argv[1]);
    return 2;
  }
  const double delay_ms = std::strtod(argv[2], &end);
  if (*end != '\0' || !(delay_ms >= 0.0 && delay_ms <= 10000.0)) {
    std::fprintf(stderr, "netdelay: DELAY_MS: expected 0..10000, got '%s'\n", argv[2]);
    return 2;
  }
  State state;
  state.delay = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(delay_ms));
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);

  nfq_handle* handle = nfq_open();
  if (handle == nullptr) return fail("nfq_open");
  nfq_q_handle* queue = nfq_create_queue(handle, static_cast<uint16_t>(queue_num), &onPacket, &state);
  if (queue == nullptr) return fail("nfq_create_queue " + std::to_string(queue_num) + " (is another netdelay holding it?)");
  if (nfq_set_mode(queue, NFQNL_COPY_META, 0) < 0) return fail("nfq_set_mode");
  // A 50 ms hold at tens of thousands of packets per second needs a long queue and a large socket
  // buffer; the kernel drops (and recv reports ENOBUFS) when either overflows.
  if (nfq_set_queue_maxlen(queue, 1u << 17) < 0) return fail("nfq_set_queue_maxlen");
  const int fd = nfq_fd(handle);
  const int rcvbuf = 64 << 20;
  setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf);
  std::fprintf(stderr, "netdelay: queue %ld, %.1f ms\n", queue_num, delay_ms);

  alignas(8) static char buf[1 << 16];
  uint64_t enobufs = 0;
  while (!g_stop) {
    int timeout_ms = 100;  // wake for stop requests
    if (!state.held.empty()) {
      const auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(state.held.front().due - Clock::now()).count();
      timeout_ms = static_cast<int>(std::max<long long>(0, std::min<long long>(wait, timeout_ms)));
    }
    pollfd p{fd, POLLIN, 0};
    const int ready = poll(&p, 1, timeout_ms);
    if (ready < 0 && errno != EINTR) return fail("poll");
    if (ready > 0) {
      // Drain what is queued without blocking, then release what is due.
      for (;;) {
        const ssize_t n = recv(fd, buf, sizeof buf, MSG_DONTWAIT);
        if (n < 0) {
          if (errno == ENOBUFS) {
            ++enobufs;
            continue;
          }
          if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) break;
          return fail("recv");
        }
        nfq_handle_packet(handle, buf, static_cast<int>(n));
      }
    }
    release(queue, state, false);
  }
  release(queue, state, true);
  std::fprintf(stderr, "netdelay: queue %ld: %llu packets delayed %.1f ms, at most %zu held, %llu ENOBUFS\n", queue_num,
               static_cast<unsigned long long>(state.delayed), delay_ms, state.most_held, static_cast<unsigned long long>(enobufs));
  nfq_destroy_queue(queue);
  nfq_close(handle);
  return 0;
}
