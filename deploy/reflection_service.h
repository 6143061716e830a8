// ReflectionService: the standard gRPC server reflection (grpc.reflection.v1alpha.ServerReflection,
// proto/grpc_reflection.proto; what grpcurl and Postman speak) for poise-ik-server, on gRPC's
// callback API, with a cap on open streams and an idle limit.
//
// Why not grpc++_reflection: it is a sync-server service, so each open reflection stream held one
// of the server's threads for as long as its client kept it open, and 100 idle streams (no token
// needed) took every thread: each Solve was refused RESOURCE_EXHAUSTED ("Server Threadpool
// Exhausted") until they closed. Here a stream holds no thread (a reactor, run on gRPC's callback
// threads only while a request is answered); beside a robot controller the IK calls come first
// and reflection, a developer's tool, gets what is left:
// - at most `max_streams` streams are open at once; one more is ended at once with
//   RESOURCE_EXHAUSTED "server reflection: N reflection streams open, the most this server allows
//   (--max-reflection-streams N) ...", so the refused client learns what is exhausted;
// - a stream that has sent no request for `idle` is ended with DEADLINE_EXCEEDED (a tool asks and
//   closes within milliseconds; an idle stream only holds a slot), which frees its slot;
// - `precheck` (the bearer token when the server has one) runs when a stream opens: a failure
//   ends it with that status, so without the token no one holds a slot.
//
// Contract:
// - Answers list_services (the names given), file_by_filename, file_containing_symbol,
//   file_containing_extension and all_extension_numbers_of_type from the generated descriptor
//   pool as grpc++_reflection does: a file comes with its transitive dependencies, an unknown
//   name is an error_response NOT_FOUND, each response echoes the request and its host.
// - Register with grpc::ServerBuilder::RegisterService; it must outlive the server. shutdown()
//   ends every open stream with UNAVAILABLE (call it before the server's Shutdown, so that idle
//   streams do not hold the shutdown to its grace period) and stops the idle watchdog thread;
//   the destructor calls it.
// - Thread-safe; openStreams() and refused() from any thread.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "proto/grpc_reflection.grpc.pb.h"

namespace poise::ikrpc {

struct ReflectionLimits {
  int max_streams = 16;                       // open streams at once
  std::chrono::milliseconds idle{30000};      // a stream without a request this long is ended
};

class ReflectionService final : public grpc::reflection::v1alpha::ServerReflection::CallbackService {
 public:
  using Request = grpc::reflection::v1alpha::ServerReflectionRequest;
  using Response = grpc::reflection::v1alpha::ServerReflectionResponse;
  using Precheck = std::function<grpc::Status(const grpc::CallbackServerContext&)>;
  using Log = std::function<void(const std::string&)>;

  ReflectionService(std::vector<std::string> services, ReflectionLimits limits, Precheck precheck, Log log);
  ~ReflectionService() override;
  ReflectionService(const ReflectionService&) = delete;
  ReflectionService& operator=(const ReflectionService&) = delete;

  void shutdown();
  int openStreams() const;
  uint64_t refused() const;

  grpc::ServerBidiReactor<Request, Response>* ServerReflectionInfo(grpc::CallbackServerContext* ctx) override;

  // The answer to one request (no state: each request gets the files it needs).
  void answer(const Request& request, Response* response) const;

 private:
  class Stream;
  void forget(Stream* s);
  void watchdog();

  const std::vector<std::string> services_;
  const ReflectionLimits limits_;
  const Precheck precheck_;
  const Log log_;
  mutable std::mutex mu_;
  std::condition_variable wake_;
  // Every stream not yet done, refused ones included (they are owned here until OnDone).
  std::map<Stream*, std::shared_ptr<Stream>> streams_;  // guarded by mu_
  int admitted_ = 0;                                     // guarded by mu_
  uint64_t refused_ = 0, idle_ended_ = 0;                // guarded by mu_
  bool stopping_ = false;                                // guarded by mu_
  std::thread watchdog_;
};

}  // namespace poise::ikrpc
