#include "deploy/ik_client.h"

#include "common/atomic_file.h"

namespace poise::ikrpc {

namespace v1 = poise::ik::v1;

Result<std::unique_ptr<IkClient>> IkClient::connect(const IkClientOptions& options) {
  if (options.target.empty()) return invalidArgument("--server: missing HOST:PORT");
  if (options.target.find(':') == std::string::npos) return invalidArgument("--server: expected HOST:PORT, got '" + options.target + "'");
  std::shared_ptr<grpc::ChannelCredentials> creds;
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);  // a batch of 1024 answers with trajectories runs to tens of MB
  if (options.tls_ca_file.empty()) {
    creds = grpc::InsecureChannelCredentials();
  } else {
    auto pem = readWholeFile(options.tls_ca_file);
    if (!pem.ok()) return invalidArgument("--tls-ca: " + pem.status().message());
    if (pem->empty()) return invalidArgument("--tls-ca: " + options.tls_ca_file + " is empty");
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = *pem;
    creds = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty()) args.SetSslTargetNameOverride(options.tls_server_name);
  }
  std::unique_ptr<IkClient> c(new IkClient());
  c->options_ = options;
  c->channel_ = grpc::CreateCustomChannel(options.target, creds, args);
  c->stub_ = v1::IkService::NewStub(c->channel_);
  return c;
}

void IkClient::prepare(grpc::ClientContext* context, std::chrono::milliseconds timeout) const {
  context->set_deadline(std::chrono::system_clock::now() + timeout);
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
}

namespace {

// A DEADLINE_EXCEEDED call's best answer from its trailer into *response (left empty without one).
template <class Response>
grpc::Status withBestAnswer(const grpc::ClientContext& context, grpc::Status status, Response* response) {
  if (status.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) return status;
  const auto& trailers = context.GetServerTrailingMetadata();
  const auto it = trailers.find(kBestAnswerTrailer);
  if (it == trailers.end() || !response->ParseFromArray(it->second.data(), static_cast<int>(it->second.size()))) response->Clear();
  return status;
}

}  // namespace

grpc::Status IkClient::solve(const v1::SolveRequest& request, v1::SolveResponse* response, std::chrono::milliseconds timeout) const {
  grpc::ClientContext context;
  prepare(&context, timeout);
  return withBestAnswer(context, stub_->Solve(&context, request, response), response);
}

grpc::Status IkClient::solveBatch(const v1::SolveBatchRequest& request, v1::SolveBatchResponse* response,
                                  std::chrono::milliseconds timeout) const {
  grpc::ClientContext context;
  prepare(&context, timeout);
  return withBestAnswer(context, stub_->SolveBatch(&context, request, response), response);
}

grpc::Status IkClient::modelInfo(v1::GetModelInfoResponse* response, std::chrono::milliseconds timeout) const {
  grpc::ClientContext context;
  prepare(&context, timeout);
  return stub_->GetModelInfo(&context, v1::GetModelInfoRequest(), response);
}

bool IkClient::waitForReady(std::chrono::milliseconds timeout) const {
  return channel_->WaitForConnected(std::chrono::system_clock::now() + timeout);
}

const char* grpcCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::UNKNOWN: return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS: return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED: return "PERMISSION_DENIED";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED: return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE: return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED: return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    default: return "UNKNOWN_CODE";
  }
}

IkClientOptions clientOptionsFromFlags(const cli::Flags& flags) {
  IkClientOptions o;
  o.target = flags.get("--server");
  o.tls_ca_file = flags.get("--tls-ca");
  o.tls_server_name = flags.get("--tls-server-name");
  o.token = flags.get("--token");
  return o;
}

}  // namespace poise::ikrpc
