// `poise view`'s HTTP server (deploy/view_server.h) over real loopback sockets, against an
// in-process fake IK service that answers GetModelInfo for the robot: it serves no file outside
// the robot's folder however the path is spelled (//, %2f, ..%2f, %2e%2e, symlinks); slow clients
// neither stall it nor hold a connection past the request deadline; a client address gets only its
// share of connections; bad query fields are 400 naming the field. Every server binds 127.0.0.1;
// every loop is bounded in count and time.
#include <arpa/inet.h>
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "deploy/ik_client.h"
#include "deploy/view_server.h"
#include "proto/ik_service.grpc.pb.h"
#include "tests/test_support.h"

namespace poise::view {
namespace {

namespace fs = std::filesystem;
namespace v1 = poise::ik::v1;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

constexpr char kSecret[] = "POISE-SECRET-MARKER-4d1f";  // the content of a file outside the robot's folder

// GetModelInfo for one robot, no policy served; every other call is UNIMPLEMENTED.
class FakeIkService final : public v1::IkService::Service {
 public:
  explicit FakeIkService(RobotModelPtr model) : model_(std::move(model)) {}
  grpc::Status GetModelInfo(grpc::ServerContext*, const v1::GetModelInfoRequest*, v1::GetModelInfoResponse* out) override {
    out->set_robot_name(model_->name);
    out->set_robot_fingerprint(model_->fingerprint);
    for (const EndEffector& e : model_->end_effectors) {
      v1::EndEffectorInfo* info = out->add_end_effectors();
      info->set_name(e.name);
      info->set_reach_radius(1.0);
      info->set_has_policy(false);
    }
    out->set_control_period_s(0.1);
    return grpc::Status::OK;
  }

 private:
  RobotModelPtr model_;
};

struct Fd {
  int fd = -1;
  explicit Fd(int f = -1) : fd(f) {}
  Fd(Fd&& o) noexcept : fd(o.fd) { o.fd = -1; }
  Fd& operator=(Fd&& o) noexcept {
    std::swap(fd, o.fd);
    return *this;
  }
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// A TCP connection from `source` (a loopback address: all of 127.0.0.0/8 is loopback on Linux) to
// 127.0.0.1:port. fd -1 when `source` cannot be bound or the connect fails.
Fd connectFrom(const std::string& source, int port) {
  Fd s(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
  sockaddr_in src{};
  src.sin_family = AF_INET;
  ::inet_pton(AF_INET, source.c_str(), &src.sin_addr);
  if (::bind(s.fd, reinterpret_cast<sockaddr*>(&src), sizeof src) != 0) return Fd();
  sockaddr_in dst{};
  dst.sin_family = AF_INET;
  dst.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &dst.sin_addr);
  if (::connect(s.fd, reinterpret_cast<sockaddr*>(&dst), sizeof dst) != 0) return Fd();
  return s;
}

// The limits are per client address: the tests make several clients from 127.0.0.2, .3, ...
bool loopbackAliasUsable() {
  Fd s(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
  sockaddr_in src{};
  src.sin_family = AF_INET;
  ::inet_pton(AF_INET, "127.0.0.2", &src.sin_addr);
  return ::bind(s.fd, reinterpret_cast<sockaddr*>(&src), sizeof src) == 0;
}

bool sendAll(int fd, const std::string& bytes) {
  size_t off = 0;
  while (off < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

struct Received {
  std::string bytes;
  bool closed = false;  // the server closed (EOF or reset) within the time
};

// Reads what arrives until the peer closes or `timeout` passes.
Received readUntilClosed(int fd, milliseconds timeout) {
  Received r;
  const auto deadline = Clock::now() + timeout;
  char buf[4096];
  while (Clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    const int left = static_cast<int>(std::chrono::duration_cast<milliseconds>(deadline - Clock::now()).count());
    if (::poll(&p, 1, std::max(left, 1)) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) {
      r.closed = true;
      return r;
    }
    r.bytes.append(buf, static_cast<size_t>(n));
  }
  return r;
}

int statusOf(const std::string& response) {
  if (response.rfind("HTTP/1.", 0) != 0 || response.size() < 12) return 0;
  return std::atoi(response.c_str() + 9);
}

struct Reply {
  int status = 0;  // 0: no HTTP answer within the time
  std::string body;
};

Reply request(int port, const std::string& method, const std::string& target, const std::string& body = "",
              const std::string& source = "127.0.0.1", milliseconds timeout = milliseconds(5000)) {
  Fd s = connectFrom(source, port);
  if (s.fd < 0) return {};
  std::string req = method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n";
  if (!body.empty()) req += "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  req += "\r\n" + body;
  if (!sendAll(s.fd, req)) return {};
  const Received r = readUntilClosed(s.fd, timeout);
  Reply reply;
  reply.status = r.closed ? statusOf(r.bytes) : 0;
  const size_t head_end = r.bytes.find("\r\n\r\n");
  if (head_end != std::string::npos) reply.body = r.bytes.substr(head_end + 4);
  return reply;
}

void writeFile(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

// A copy of the default robot in a temporary folder whose URDF names mesh files: one real, one
// symlink inside the folder, and two symlinks that lead out of it; a secret file beside the folder.
class ViewServerTest : public ::testing::Test {
 protected:
  void SetUp() override { root_ = fs::path(::testing::TempDir()) / ("poise_view_server_" + std::to_string(::getpid())); }
  void TearDown() override {
    if (server_) server_->stop();
    if (grpc_) grpc_->Shutdown(std::chrono::system_clock::now() + milliseconds(1000));
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  void start(ViewOptions options = ViewOptions()) {
    fs::remove_all(root_);
    const fs::path robot = root_ / "robot", outside = root_ / "outside";
    writeFile(outside / "secret.txt", kSecret);
    writeFile(robot / "meshes/ok.stl", "solid ok\nendsolid ok\n");
    fs::create_symlink("ok.stl", robot / "meshes/alias.stl");
    fs::create_symlink("../../outside/secret.txt", robot / "meshes/out.stl");
    fs::create_symlink("../outside", robot / "escape");
    fs::copy_file(test::defaultRobotPath(), robot / "poise_humanoid.yaml");
    std::ifstream in(std::string(POISE_MODELS_DIR) + "/poise_humanoid.urdf");
    std::string urdf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::string visuals;
    for (const char* m : {"meshes/ok.stl", "meshes/alias.stl", "meshes/out.stl", "escape/secret.txt"})
      visuals += std::string("<visual><geometry><mesh filename=\"package://poise_humanoid/") + m + "\"/></geometry></visual>";
    const std::string anchor = "<link name=\"pelvis\">";
    ASSERT_NE(urdf.find(anchor), std::string::npos);
    urdf.insert(urdf.find(anchor) + anchor.size(), visuals);
    writeFile(robot / "poise_humanoid.urdf", urdf);
    // The page and its packages: stand-ins, so the test needs no npm install.
    writeFile(root_ / "web/index.html", "<!doctype html><title>stand-in</title>");
    writeFile(root_ / "vendor/three/build/three.module.js", "export {};");

    auto model = loadRobotModel((robot / "poise_humanoid.yaml").string());
    ASSERT_TRUE(model.ok()) << model.status().message();
    model_ = *model;
    ik_ = std::make_unique<FakeIkService>(model_);
    grpc::ServerBuilder builder;
    int grpc_port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &grpc_port);
    builder.RegisterService(ik_.get());
    grpc_ = builder.BuildAndStart();
    ASSERT_TRUE(grpc_ && grpc_port > 0);
    ikrpc::IkClientOptions client_options;
    client_options.target = "127.0.0.1:" + std::to_string(grpc_port);
    auto client = ikrpc::IkClient::connect(client_options);
    ASSERT_TRUE(client.ok()) << client.status().message();
    options.host = "127.0.0.1";
    options.port = 0;
    options.web_root = (root_ / "web").string();
    options.vendor_root = (root_ / "vendor").string();
    options.rpc_timeout = milliseconds(3000);
    auto server = ViewServer::start(model_, std::shared_ptr<const ikrpc::IkClient>(std::move(*client)), options);
    ASSERT_TRUE(server.ok()) << server.status().message();
    server_ = std::move(*server);
    port_ = server_->port();
  }

  fs::path root_;
  RobotModelPtr model_;
  std::unique_ptr<FakeIkService> ik_;
  std::unique_ptr<grpc::Server> grpc_;
  std::unique_ptr<ViewServer> server_;
  int port_ = 0;
};

TEST_F(ViewServerTest, ServesNoFileOutsideTheRobotFolderHoweverSpelled) {
  start();
  // What the URDF names inside the folder is served, through a symlink that stays inside too.
  for (const char* ok : {"/robot/mesh/poise_humanoid/meshes/ok.stl", "/robot/mesh/poise_humanoid/meshes/alias.stl"}) {
    const Reply r = request(port_, "GET", ok);
    EXPECT_EQ(r.status, 200) << ok;
    EXPECT_EQ(r.body.rfind("solid ok", 0), 0u) << ok;
  }
  const std::string secret = (root_ / "outside/secret.txt").string();
  const std::vector<std::string> attacks = {
      "/robot/mesh//etc/passwd", "/robot/mesh/%2fetc%2fpasswd", "/robot/mesh//proc/self/cmdline", "/robot/mesh//proc/self/environ",
      "/robot/mesh/%2Fproc%2Fself%2Fenviron", "/robot/mesh/poise_humanoid//etc/passwd", "/robot/mesh/x/%2fetc%2fpasswd",
      "/robot/mesh/" + secret, "/robot/mesh//" + secret,
      "/robot/mesh/..%2foutside%2fsecret.txt", "/robot/mesh/%2e%2e/outside/secret.txt", "/robot/mesh/%2E%2E%2Foutside/secret.txt",
      "/robot/mesh/poise_humanoid/%2e%2e/%2e%2e/outside/secret.txt", "/robot/mesh/poise_humanoid/meshes/..%2f..%2f..%2foutside/secret.txt",
      // Symlinks out of the folder, named by the URDF or not.
      "/robot/mesh/poise_humanoid/meshes/out.stl", "/robot/mesh/poise_humanoid/escape/secret.txt", "/robot/mesh/escape/secret.txt",
      "/robot/mesh/meshes/out.stl",
      // Empty and dot segments, a NUL.
      "/robot/mesh/poise_humanoid/meshes//ok.stl", "/robot/mesh/poise_humanoid/./meshes/ok.stl", "/robot/mesh/poise_humanoid/meshes/ok.stl%00",
      // The page's own folders.
      "/..%2f..%2f..%2fetc%2fpasswd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/vendor/..%2f..%2foutside%2fsecret.txt",
      "/vendor/%2e%2e/%2e%2e/outside/secret.txt", "//etc/passwd", "/vendor//etc/passwd"};
  for (const std::string& path : attacks) {
    const Reply r = request(port_, "GET", path);
    // Only the size of a body is printed: it may be a file of this machine.
    EXPECT_TRUE(r.status == 400 || r.status == 404) << path << ": HTTP " << r.status << ", " << r.body.size() << " bytes";
    EXPECT_EQ(r.body.find(kSecret), std::string::npos) << path;
    EXPECT_EQ(r.body.find("root:"), std::string::npos) << path;
    EXPECT_EQ(r.body.find("test_view_server"), std::string::npos) << path;  // our own cmdline / environ
    if (r.status == 400 || r.status == 404) {
      EXPECT_NE(r.body.find("\"error\""), std::string::npos) << path << ": " << r.body;
    }
  }
  // The model lists what it serves: the symlinks out of the folder are not there.
  const Reply model = request(port_, "GET", "/api/model");
  ASSERT_EQ(model.status, 200);
  const nlohmann::json files = nlohmann::json::parse(model.body)["mesh_files"];
  EXPECT_TRUE(files["/robot/mesh/poise_humanoid/meshes/ok.stl"].get<bool>());
  EXPECT_FALSE(files["/robot/mesh/poise_humanoid/meshes/out.stl"].get<bool>());
  EXPECT_FALSE(files["/robot/mesh/poise_humanoid/escape/secret.txt"].get<bool>());
}

TEST_F(ViewServerTest, BadQueryFieldsAre400NamingTheField) {
  start();
  auto errorOf = [](const Reply& r) {
    const nlohmann::json j = nlohmann::json::parse(r.body, nullptr, false);
    return j.is_object() && j.contains("error") && j["error"].is_string() ? j["error"].get<std::string>() : "(no JSON error: '" + r.body + "')";
  };
  const Reply route = request(port_, "POST", "/api/solve", R"({"hand": "right", "goal": [0.15, -0.12, 0.55], "route": 7})");
  EXPECT_EQ(route.status, 400);
  EXPECT_NE(errorOf(route).find("route"), std::string::npos) << errorOf(route);
  // The policy's route on a server that serves no policy for the hand: said so, not NOT_REACHED in 0 steps.
  const Reply policy = request(port_, "POST", "/api/solve", R"({"hand": "right", "goal": [0.15, -0.12, 0.55], "route": "policy"})");
  EXPECT_EQ(policy.status, 400);
  EXPECT_NE(errorOf(policy).find("route"), std::string::npos) << errorOf(policy);
  EXPECT_NE(errorOf(policy).find("no policy"), std::string::npos) << errorOf(policy);
  for (const char* seed : {"-1", "+1", "1.5", "1e3", "%201", "18446744073709551616", "99999999999999999999999", "0x10", ""}) {
    const Reply r = request(port_, "GET", std::string("/api/goal?hand=right&seed=") + seed);
    EXPECT_EQ(r.status, 400) << "seed '" << seed << "': " << r.body;
    EXPECT_NE(errorOf(r).find("seed"), std::string::npos) << "seed '" << seed << "': " << errorOf(r);
  }
  const Reply good = request(port_, "GET", "/api/goal?hand=right&seed=18446744073709551615");
  ASSERT_EQ(good.status, 200) << good.body;
  EXPECT_EQ(nlohmann::json::parse(good.body)["seed"].get<uint64_t>(), 18446744073709551615ull);
}

// httplib grows a header line without bound (memory); a body over the payload limit is 413.
TEST_F(ViewServerTest, OversizedHeadIs431AndOversizedBody413) {
  start();
  Fd s = connectFrom("127.0.0.1", port_);
  ASSERT_GE(s.fd, 0);
  ::fcntl(s.fd, F_SETFL, O_NONBLOCK);
  const std::string head = "GET /robot/urdf HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + std::string(1 << 20, 'a');
  size_t sent = 0;
  Received got;
  for (int i = 0; i < 200 && !got.closed; ++i) {  // until cut: at most ~4 s
    const ssize_t n = sent < head.size() ? ::send(s.fd, head.data() + sent, head.size() - sent, MSG_NOSIGNAL) : 0;
    if (n > 0) sent += static_cast<size_t>(n);
    const Received r = readUntilClosed(s.fd, milliseconds(20));
    got.bytes += r.bytes;
    got.closed = r.closed;
  }
  EXPECT_TRUE(got.closed) << sent << " bytes of head sent";
  EXPECT_EQ(statusOf(got.bytes), 431) << got.bytes.substr(0, 80);
  const Reply body = request(port_, "POST", "/api/solve", std::string(200000, 'x'));
  EXPECT_EQ(body.status, 413);
  EXPECT_NE(body.body.find("64 KiB"), std::string::npos) << body.body;
}

// Clients that trickle header bytes (each byte renewed httplib's per-read timeout) held every
// thread of the server: 8 were enough. A good request is answered while 50 are connected.
TEST_F(ViewServerTest, GoodRequestAnsweredWhileFiftySlowClientsTrickle) {
  if (!loopbackAliasUsable()) GTEST_SKIP() << "cannot bind 127.0.0.2 (loopback alias) here";
  start();
  // 10 of them from the good client's own address (within its share), 40 from another.
  std::vector<Fd> slow;
  for (int i = 0; i < 50; ++i) {
    Fd s = connectFrom(i < 10 ? "127.0.0.1" : "127.0.0.2", port_);
    if (s.fd < 0) continue;
    ::fcntl(s.fd, F_SETFL, O_NONBLOCK);
    ::send(s.fd, "GET /robot/urdf HTTP/1.1\r\nHost: 127.0.0.1\r\n", 44, MSG_NOSIGNAL);
    slow.push_back(std::move(s));
  }
  ASSERT_EQ(slow.size(), 50u);
  // Trickle one header byte per connection every 100 ms while a good request is made.
  std::atomic<bool> trickling{true};
  std::thread trickler([&] {
    for (int round = 0; round < 100 && trickling; ++round) {  // at most 10 s
      for (Fd& s : slow) ::send(s.fd, "X", 1, MSG_NOSIGNAL | MSG_DONTWAIT);
      std::this_thread::sleep_for(milliseconds(100));
    }
  });
  std::this_thread::sleep_for(milliseconds(600));
  const auto t0 = Clock::now();
  const Reply good = request(port_, "GET", "/robot/urdf", "", "127.0.0.1", milliseconds(3000));
  const double good_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  trickling = false;
  trickler.join();
  EXPECT_EQ(good.status, 200) << "a good request with 50 slow clients connected: no answer in " << good_ms << " ms";
  EXPECT_NE(good.body.find("<robot"), std::string::npos);
  std::printf("good request: HTTP %d after %.1f ms with 50 trickling clients connected\n", good.status, good_ms);
  const auto t_stop = Clock::now();
  slow.clear();
  server_->stop();
  std::printf("stopped in %.1f ms\n", std::chrono::duration<double, std::milli>(Clock::now() - t_stop).count());
}

// One deadline for the whole request: a client sending a header byte every 100 ms is cut at the
// request deadline (408), not kept for as long as it trickles.
TEST_F(ViewServerTest, TricklingRequestIsCutAtTheRequestDeadline) {
  ViewOptions options;
  options.request_timeout = milliseconds(1000);
  start(options);
  Fd s = connectFrom("127.0.0.1", port_);
  ASSERT_GE(s.fd, 0);
  const auto t0 = Clock::now();
  ASSERT_TRUE(sendAll(s.fd, "GET /robot/urdf HTTP/1.1\r\n"));
  Received got;
  for (int i = 0; i < 60 && !got.closed; ++i) {  // at most ~6 s
    ::send(s.fd, "X", 1, MSG_NOSIGNAL);
    const Received r = readUntilClosed(s.fd, milliseconds(100));
    got.bytes += r.bytes;
    got.closed = r.closed;
  }
  const double cut_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  EXPECT_TRUE(got.closed) << "still open after " << cut_ms << " ms of trickling";
  EXPECT_LT(cut_ms, 2500.0);
  EXPECT_GE(cut_ms, 900.0);
  EXPECT_EQ(statusOf(got.bytes), 408) << got.bytes.substr(0, 80);
  std::printf("trickling request cut after %.0f ms (request deadline 1000 ms)\n", cut_ms);
}

// Connections over a client address's share, or over the total, are answered 503 and closed at
// once; the others stay open; closed connections free their slots.
TEST_F(ViewServerTest, ConnectionsAreLimitedPerClientAndInTotal) {
  if (!loopbackAliasUsable()) GTEST_SKIP() << "cannot bind 127.0.0.2 (loopback alias) here";
  ViewOptions options;
  options.max_connections_per_client = 4;
  options.max_connections = 6;
  options.request_timeout = milliseconds(4000);
  options.idle_timeout = milliseconds(4000);
  start(options);
  auto openIdle = [&](const std::string& source, int n) {
    std::vector<Fd> fds;
    for (int i = 0; i < n; ++i) fds.push_back(connectFrom(source, port_));
    return fds;
  };
  // Refused: answered 503 naming the limit, and closed. Open: nothing received, not closed.
  auto count = [](const std::vector<Fd>& fds, int* refused, int* open) {
    std::this_thread::sleep_for(milliseconds(300));
    *refused = *open = 0;
    for (const Fd& s : fds) {
      const Received r = readUntilClosed(s.fd, milliseconds(20));
      if (r.closed && statusOf(r.bytes) == 503 && r.bytes.find("connections") != std::string::npos) ++*refused;
      if (!r.closed && r.bytes.empty()) ++*open;
    }
  };
  int refused = 0, n_open = 0;
  std::vector<Fd> a = openIdle("127.0.0.2", 6);
  count(a, &refused, &n_open);
  EXPECT_EQ(refused, 2) << "127.0.0.2 opened 6, its share is 4";
  EXPECT_EQ(n_open, 4);
  std::vector<Fd> b = openIdle("127.0.0.3", 3);
  count(b, &refused, &n_open);
  EXPECT_EQ(refused, 1) << "127.0.0.3 opened 3 with 4 open of the 6 in total";
  EXPECT_EQ(n_open, 2);
  // Closing 127.0.0.2's connections frees their slots: a request is answered again (bounded retries).
  a.clear();
  int status = 0;
  for (int i = 0; i < 20 && status != 200; ++i) {
    status = request(port_, "GET", "/robot/urdf", "", "127.0.0.4", milliseconds(1000)).status;
    if (status != 200) std::this_thread::sleep_for(milliseconds(100));
  }
  EXPECT_EQ(status, 200);
}

}  // namespace
}  // namespace poise::view
