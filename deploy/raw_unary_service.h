// RawUnaryService: a grpc::Service for the sync server whose unary methods receive the request's
// bytes and parse them here. gRPC's generated sync handlers parse before the method runs and
// answer bytes that are no valid message with INTERNAL and an empty message; a client sending
// them made a mistake, so they get INVALID_ARGUMENT naming the message type instead.
//
// Contract:
// - addUnary<Request, Response>(path, handler) registers the unary method `path`
//   ("/package.Service/Method", as the .proto names it). A call runs `precheck` first (e.g. the
//   bearer token: unauthenticated callers learn nothing about parsing), then parses the bytes:
//   failure is INVALID_ARGUMENT "request: cannot parse <Request type> (<N> bytes)". Then the
//   handler; its response is serialized and sent only when it returns OK (gRPC sends no message
//   with another status; trailing metadata set on the context goes out either way).
// - Register every method before grpc::ServerBuilder::RegisterService; the service must outlive
//   the server. Server reflection and health see it as the named service (gRPC takes the service
//   name from the method paths; reflection takes descriptors from the linked generated code).
// - Thread-safe as far as the handlers are: the service itself holds no per-call state.
#pragma once

#include <grpcpp/impl/rpc_service_method.h>
#include <grpcpp/impl/service_type.h>
#include <grpcpp/server_context.h>
#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/method_handler.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <grpcpp/impl/codegen/proto_utils.h>

#include <deque>
#include <functional>
#include <string>
#include <utility>

namespace poise::ikrpc {

class RawUnaryService : public grpc::Service {
 public:
  using Precheck = std::function<grpc::Status(grpc::ServerContext*)>;
  explicit RawUnaryService(Precheck precheck) : precheck_(std::move(precheck)) {}

  template <class Request, class Response>
  void addUnary(const std::string& path, std::function<grpc::Status(grpc::ServerContext*, const Request&, Response*)> handler) {
    paths_.push_back(path);  // RpcMethod keeps the pointer, so the string stays here (a deque never moves it)
    auto raw = [this, handler = std::move(handler)](RawUnaryService*, grpc::ServerContext* ctx, const grpc::ByteBuffer* in,
                                                    grpc::ByteBuffer* out) -> grpc::Status {
      if (grpc::Status st = precheck_(ctx); !st.ok()) return st;
      Request request;
      if (grpc::Status st = parse(*in, &request); !st.ok()) return st;
      Response response;
      if (grpc::Status st = handler(ctx, request, &response); !st.ok()) return st;
      bool own = false;
      return grpc::SerializationTraits<Response>::Serialize(response, out, &own);
    };
    AddMethod(new grpc::internal::RpcServiceMethod(
        paths_.back().c_str(), grpc::internal::RpcMethod::NORMAL_RPC,
        new grpc::internal::RpcMethodHandler<RawUnaryService, grpc::ByteBuffer, grpc::ByteBuffer>(std::move(raw), this)));
  }

  // The bytes of `in` as a Message, or INVALID_ARGUMENT naming its type and the size.
  template <class Message>
  static grpc::Status parse(const grpc::ByteBuffer& in, Message* message) {
    const size_t size = in.Valid() ? in.Length() : 0;
    bool ok = true;
    if (size > 0) {
      grpc::ByteBuffer copy(in);  // shares the slices; the reader consumes its own handle
      grpc::ProtoBufferReader reader(&copy);
      ok = reader.status().ok() && message->ParseFromZeroCopyStream(&reader);
    }
    if (ok) return grpc::Status::OK;
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "request: cannot parse " + Message::descriptor()->full_name() + " (" + std::to_string(size) + " bytes)");
  }

 private:
  Precheck precheck_;
  std::deque<std::string> paths_;
};

}  // namespace poise::ikrpc
