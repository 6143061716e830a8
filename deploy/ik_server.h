// IkServer: the gRPC IK service (poise.ik.v1.IkService, proto/ik_service.proto) over an IkSolver,
// plus the standard grpc.health.v1.Health service and server reflection; the poise-ik-server
// process (deploy/ik_server_main.cpp) only parses flags and wires this.
//
// Contract:
// - create() loads the robot and the policy (the shipped models/poise_fast_policy.bin unless told
//   otherwise; policy_path "none" serves refinement only) and builds the solver; errors name the
//   file or flag. start() binds (listen "127.0.0.1:50051" by default; port 0 picks a free port,
//   see port()) and serves on a thread pool sized to the cores (sync server); it returns once the
//   server accepts calls.
// - Queries: the IkService methods take the request's bytes (deploy/raw_unary_service.h): bytes
//   that do not parse are INVALID_ARGUMENT naming the message type; every request converts and
//   validates through deploy/ik_convert.h; bad input is INVALID_ARGUMENT naming the field and never
//   stops the server. A call that was cancelled is answered CANCELLED.
// - Deadlines: the call's deadline, 2 ms early, is each solve's planning deadline
//   (IkOptions::deadline). A call whose deadline passed before solving is DEADLINE_EXCEEDED; one
//   whose solver stopped at it short of the tolerance (IkSolution::stopped_at_deadline), or that
//   finished past it, is DEADLINE_EXCEEDED with the answer so far serialized in the binary trailer
//   kBestAnswerTrailer (at most 7 KiB: paths, then a batch's last results, left out to fit).
//   SolveBatch also checks between queries and ends at the first query cut short.
// - Auth: with a token, IkService calls and reflection streams need metadata "authorization:
//   Bearer <token>" (compared in constant time), else UNAUTHENTICATED. Health stays open (load
//   balancers and probes check it without credentials). With tls_cert_file and tls_key_file the
//   port serves TLS only.
// - Streams never starve the IK calls: only the unary IkService methods run on the sync server's
//   threads. Reflection (deploy/reflection_service.h) and health watches (gRPC's default health
//   service) are callback services that hold no thread while open; reflection streams are capped
//   (max_reflection_streams, one more is RESOURCE_EXHAUSTED naming the cap) and ended after
//   reflection_idle without a request.
// - Binding: the port is the server's alone (GRPC_ARG_ALLOW_REUSEPORT off): a second server on it
//   fails start() naming the address, instead of sharing the port with the first (SO_REUSEPORT,
//   gRPC's default, spread the connections between both).
// - Hot reload: the served solver is a std::shared_ptr<const IkSolver> swapped under a mutex; a call
//   keeps the solver it started with. policy_watch: inotify on the policy file's folder; when the
//   file's content changes (write + close, or an atomic rename over it) it is loaded and checked
//   (checksum, robot fingerprint, shapes); a bad file is logged and the old policy keeps serving.
//   follow_training: subscribes to the DDS weights topic (proto/dds_transport.h, transient-local,
//   so the latest weights arrive at once) as poise-actor does. Weights must fit the served policy's
//   robot, state layout and action size (else rejected, counted and logged per reason, naming the
//   layout they are for), and replace the policy of their hand only when they are of its lineage
//   (same preset and residual mode) and of a higher version (a hand without a policy takes the
//   first that fit): a new learner counts its updates from 0, so its untrained first weights never
//   replace a trained policy. follow_any also takes
//   another lineage, and the first weights from the topic whatever their version (then newer
//   ones). Weights not taken are counted and logged ("weights version V not taken: ...").
// - shutdown(grace): health NOT_SERVING, stops accepting, lets calls in flight finish for up to
//   `grace`, cancels the rest, stops the watcher threads and joins them. The destructor calls it.
// - Thread-safe: start() and shutdown() from one owning thread; everything else from any thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "common/environment.h"
#include "common/status.h"
#include "deploy/ik_convert.h"
#include "proto/dds_network.h"
#include "ik/ik_solver.h"

namespace poise::ikrpc {

struct IkServerConfig {
  std::string robot_path;              // empty: the default robot (models/poise_humanoid.yaml)
  std::string policy_path;             // empty: models/poise_fast_policy.bin; "none": no policy
  std::string listen = "127.0.0.1:50051";
  std::string tls_cert_file, tls_key_file;  // PEM; both or neither
  std::string token;                   // bearer token; empty: no auth
  bool policy_watch = false;           // reload policy_path when its content changes
  // A listen address other than loopback needs TLS and a token, or this (plaintext and/or no auth
  // on a network, logged as a warning at start).
  bool insecure = false;
  bool follow_training = false;        // take newer weights of the served lineage from the DDS weights topic
  bool follow_any = false;             // with follow_training: any lineage, the first weights whatever their version
  uint32_t domain_id = 0;              // DDS domain for follow_training
  dds::NetworkConfig network;          // its interface and peers (proto/dds_network.h)
  int threads = 0;                     // serving threads; 0: the number of cores
  int max_batch = kDefaultMaxBatch;
  // Reflection is a developer's tool (grpcurl opens a stream, asks, closes it within milliseconds):
  // a few streams at once are plenty, and an idle one only holds a slot.
  int max_reflection_streams = 16;
  std::chrono::milliseconds reflection_idle{30000};

  Status validate() const;
};

// Whether HOST:PORT names a loopback host (127.0.0.0/8, ::1, localhost): only then may the server
// run without TLS and a token unless told --insecure.
bool listensOnLoopbackOnly(const std::string& listen);

// The solver being served and what is known about its policy; immutable once published.
struct ServedSolver {
  std::shared_ptr<const IkSolver> solver;
  ServedPolicy policy;
};

class IkServer {
 public:
  static Result<std::unique_ptr<IkServer>> create(IkServerConfig config);
  ~IkServer();
  IkServer(const IkServer&) = delete;
  IkServer& operator=(const IkServer&) = delete;

  Status start();
  // The bound port (after start()).
  int port() const;
  void shutdown(std::chrono::milliseconds grace = std::chrono::milliseconds(2000));

  std::shared_ptr<const ServedSolver> current() const;
  uint64_t reloads() const;
  const IkServerConfig& config() const { return config_; }

  // Hot reload entry points (the watchers call them; usable directly). Both keep the served solver
  // when the new policy is rejected and return why.
  Status reloadPolicyFile();
  Status offerPolicy(Policy policy, const std::string& source);

  class Impl;

 private:
  explicit IkServer(IkServerConfig config);
  IkServerConfig config_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace poise::ikrpc
