// IkClient: a small client of poise.ik.v1.IkService (proto/ik_service.proto) for the `poise ik`
// subcommand, the tests and the benchmarks: one channel (plaintext, or TLS with a CA file), the
// bearer token attached to every call, and a deadline on every call.
//
// Contract:
// - connect() validates the options and reads the CA file (a missing or empty file is an
//   invalidArgument naming the flag); the channel itself connects lazily on the first call.
// - Every call takes a timeout (the gRPC deadline) and returns the gRPC status as it came. When
//   solve() or solveBatch() end DEADLINE_EXCEEDED and the server sent its best safe answer so far
//   (the binary trailer kBestAnswerTrailer, proto/ik_service.proto), *response holds that answer;
//   else it stays empty (a SolveResponse with status SOLVE_STATUS_UNSPECIFIED, a batch with no
//   results).
// - Thread-safe: the stub and channel may be shared by any number of threads.
// - No solver, no LibTorch: links only the generated messages and gRPC.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "common/cli_flags.h"
#include "common/status.h"
#include "proto/ik_service.grpc.pb.h"

namespace poise::ikrpc {

// The trailing metadata entry of a DEADLINE_EXCEEDED Solve / SolveBatch: the response message so
// far, serialized (binary metadata: the name ends in -bin).
inline constexpr char kBestAnswerTrailer[] = "poise-best-answer-bin";

struct IkClientOptions {
  std::string target;           // HOST:PORT
  std::string tls_ca_file;      // PEM of the CA (or the self-signed server cert); empty: plaintext
  std::string tls_server_name;  // overrides the name checked against the certificate (empty: host)
  std::string token;            // bearer token; empty: none sent
};

// The client flags every command shares: --server, --tls-ca, --tls-server-name, --token.
IkClientOptions clientOptionsFromFlags(const cli::Flags& flags);

class IkClient {
 public:
  static Result<std::unique_ptr<IkClient>> connect(const IkClientOptions& options);

  grpc::Status solve(const poise::ik::v1::SolveRequest& request, poise::ik::v1::SolveResponse* response,
                     std::chrono::milliseconds timeout) const;
  grpc::Status solveBatch(const poise::ik::v1::SolveBatchRequest& request, poise::ik::v1::SolveBatchResponse* response,
                          std::chrono::milliseconds timeout) const;
  grpc::Status modelInfo(poise::ik::v1::GetModelInfoResponse* response, std::chrono::milliseconds timeout) const;
  // Blocks until the channel is ready or the timeout passes.
  bool waitForReady(std::chrono::milliseconds timeout) const;
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  IkClient() = default;
  void prepare(grpc::ClientContext* context, std::chrono::milliseconds timeout) const;
  IkClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<poise::ik::v1::IkService::Stub> stub_;
};

// "INVALID_ARGUMENT", "UNAUTHENTICATED", ... for messages.
const char* grpcCodeName(grpc::StatusCode code);

}  // namespace poise::ikrpc
