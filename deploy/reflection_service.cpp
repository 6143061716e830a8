#include "deploy/reflection_service.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>

#include <algorithm>
#include <unordered_set>
#include <utility>

namespace poise::ikrpc {

using Clock = std::chrono::steady_clock;

namespace {

// First few, then every 100th: a flood of refused streams must not flood the log.
bool worthLogging(uint64_t n) { return n <= 5 || n % 100 == 0; }

// The file and, depth first, the files it imports; each once per response.
void addFileWithDependencies(const google::protobuf::FileDescriptor* file, std::unordered_set<std::string>* seen,
                             grpc::reflection::v1alpha::FileDescriptorResponse* out) {
  if (!seen->insert(file->name()).second) return;
  google::protobuf::FileDescriptorProto proto;
  file->CopyTo(&proto);
  out->add_file_descriptor_proto(proto.SerializeAsString());
  for (int i = 0; i < file->dependency_count(); ++i) addFileWithDependencies(file->dependency(i), seen, out);
}

}  // namespace

// One stream: reads a request, writes its answer, reads the next. Every gRPC operation is started
// under mu_, so Finish (from the watchdog or shutdown) never races a read or write being started;
// each callback holds a reference to the stream (the registry owns it until OnDone), so the stream
// outlives its own lock even if OnDone ran on another thread meanwhile.
class ReflectionService::Stream final : public grpc::ServerBidiReactor<Request, Response>, public std::enable_shared_from_this<Stream> {
 public:
  explicit Stream(ReflectionService* owner) : owner_(owner) {}

  bool admitted = false;  // counted against max_streams; written before begin(), under the owner's mu_

  // Starts reading, or ends the stream at once with `refusal`.
  void begin(const grpc::Status& refusal) {
    const std::shared_ptr<Stream> keep = shared_from_this();
    std::lock_guard<std::mutex> lock(mu_);
    last_ = Clock::now();
    if (!refusal.ok()) return finishLocked(refusal);
    StartRead(&request_);
  }

  // Ends the stream when it has waited for a request since before now - idle (*ended = true);
  // returns when to look again.
  Clock::time_point endIfIdle(Clock::time_point now, std::chrono::milliseconds idle, bool* ended) {
    const std::shared_ptr<Stream> keep = shared_from_this();
    std::lock_guard<std::mutex> lock(mu_);
    *ended = false;
    if (finished_) return Clock::time_point::max();
    if (writing_) return now + idle;  // an answer is on its way: not idle
    if (now - last_ < idle) return last_ + idle;
    *ended = true;
    finishLocked(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                              "server reflection: no request for " + std::to_string(idle.count()) +
                                  " ms, so the server closed this idle stream to free its slot (--reflection-idle-ms)"));
    return Clock::time_point::max();
  }

  // Ends the stream with `status` (after the write in flight, if any).
  void end(const grpc::Status& status) {
    const std::shared_ptr<Stream> keep = shared_from_this();
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    if (writing_) {
      pending_end_ = status;
      end_pending_ = true;
      return;
    }
    finishLocked(status);
  }

  void OnReadDone(bool ok) override {
    const std::shared_ptr<Stream> keep = shared_from_this();
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    if (!ok) return finishLocked(grpc::Status::OK);  // the client closed its side, or the call ended
    last_ = Clock::now();
    response_.Clear();
    owner_->answer(request_, &response_);
    writing_ = true;
    StartWrite(&response_);
  }

  void OnWriteDone(bool ok) override {
    const std::shared_ptr<Stream> keep = shared_from_this();
    std::lock_guard<std::mutex> lock(mu_);
    writing_ = false;
    last_ = Clock::now();
    if (finished_) return;
    if (end_pending_) return finishLocked(pending_end_);
    if (!ok) return finishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "server reflection: the answer could not be sent"));
    StartRead(&request_);
  }

  void OnDone() override { owner_->forget(this); }  // may delete this stream: nothing after it

 private:
  void finishLocked(const grpc::Status& status) {
    finished_ = true;
    Finish(status);
  }

  ReflectionService* const owner_;
  std::mutex mu_;
  Request request_;    // guarded by mu_
  Response response_;  // guarded by mu_
  Clock::time_point last_;  // guarded by mu_: the stream opened, or a request or answer went through
  bool writing_ = false, finished_ = false, end_pending_ = false;  // guarded by mu_
  grpc::Status pending_end_;                                       // guarded by mu_
};

ReflectionService::ReflectionService(std::vector<std::string> services, ReflectionLimits limits, Precheck precheck, Log log)
    : services_(std::move(services)), limits_(limits), precheck_(std::move(precheck)), log_(std::move(log)) {
  watchdog_ = std::thread([this] { watchdog(); });
}

ReflectionService::~ReflectionService() {
  shutdown();
  // The server's Shutdown has ended every call; their OnDone may still be on its way.
  std::unique_lock<std::mutex> lock(mu_);
  wake_.wait_for(lock, std::chrono::seconds(2), [this] { return streams_.empty(); });
}

void ReflectionService::shutdown() {
  std::vector<std::shared_ptr<Stream>> open;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return;
    stopping_ = true;
    for (const auto& [p, s] : streams_) open.push_back(s);
  }
  wake_.notify_all();
  for (const std::shared_ptr<Stream>& s : open) s->end(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server reflection: the server is shutting down"));
  open.clear();
  if (watchdog_.joinable()) watchdog_.join();
}

int ReflectionService::openStreams() const {
  std::lock_guard<std::mutex> lock(mu_);
  return admitted_;
}

uint64_t ReflectionService::refused() const {
  std::lock_guard<std::mutex> lock(mu_);
  return refused_;
}

grpc::ServerBidiReactor<ReflectionService::Request, ReflectionService::Response>* ReflectionService::ServerReflectionInfo(
    grpc::CallbackServerContext* ctx) {
  auto stream = std::make_shared<Stream>(this);
  grpc::Status refusal = precheck_ ? precheck_(*ctx) : grpc::Status::OK;
  uint64_t refused = 0;
  int open = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (refusal.ok() && stopping_) refusal = grpc::Status(grpc::StatusCode::UNAVAILABLE, "server reflection: the server is shutting down");
    if (refusal.ok() && admitted_ >= limits_.max_streams) {
      open = admitted_;
      refused = ++refused_;
      refusal = grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                             "server reflection: " + std::to_string(open) + " reflection streams open, the most this server allows (" +
                                 "--max-reflection-streams " + std::to_string(limits_.max_streams) + "); each ends after " +
                                 std::to_string(limits_.idle.count()) + " ms without a request; IK calls are not affected");
    } else if (refusal.ok()) {
      stream->admitted = true;
      ++admitted_;
    }
    streams_.emplace(stream.get(), stream);
  }
  if (refused > 0 && log_ && worthLogging(refused))
    log_("reflection stream refused (" + std::to_string(refused) + " so far): " + std::to_string(open) + " open, --max-reflection-streams " +
         std::to_string(limits_.max_streams));
  stream->begin(refusal);
  return stream.get();
}

void ReflectionService::forget(Stream* s) {
  std::shared_ptr<Stream> last;  // released after the lock: it may be the last owner
  {
    std::lock_guard<std::mutex> lock(mu_);
    const auto it = streams_.find(s);
    if (it == streams_.end()) return;
    last = std::move(it->second);
    if (s->admitted) --admitted_;
    streams_.erase(it);
  }
  wake_.notify_all();  // the destructor waits for the registry to empty
}

// Ends idle streams; sleeps until the earliest one could be idle (a condition variable with a
// deadline, woken early by shutdown). Streams opened meanwhile expire after the wake-up anyway.
void ReflectionService::watchdog() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    std::vector<std::shared_ptr<Stream>> open;
    for (const auto& [p, s] : streams_)
      if (s->admitted) open.push_back(s);
    lock.unlock();  // Finish may run OnDone, which takes mu_
    const Clock::time_point now = Clock::now();
    Clock::time_point next = now + limits_.idle;
    uint64_t ended = 0;
    for (const std::shared_ptr<Stream>& s : open) {
      bool e = false;
      next = std::min(next, s->endIfIdle(now, limits_.idle, &e));
      ended += e;
    }
    open.clear();
    lock.lock();
    for (uint64_t i = 0; i < ended; ++i)
      if (log_ && worthLogging(++idle_ended_)) log_("idle reflection stream closed (" + std::to_string(idle_ended_) + " so far)");
    if (!stopping_) wake_.wait_until(lock, next);
  }
}

void ReflectionService::answer(const Request& request, Response* response) const {
  const google::protobuf::DescriptorPool* pool = google::protobuf::DescriptorPool::generated_pool();
  grpc::Status status = grpc::Status::OK;
  std::unordered_set<std::string> seen;
  switch (request.message_request_case()) {
    case Request::kFileByFilename: {
      const google::protobuf::FileDescriptor* f = pool->FindFileByName(request.file_by_filename());
      if (f == nullptr) status = grpc::Status(grpc::StatusCode::NOT_FOUND, "File not found.");
      else addFileWithDependencies(f, &seen, response->mutable_file_descriptor_response());
      break;
    }
    case Request::kFileContainingSymbol: {
      const google::protobuf::FileDescriptor* f = pool->FindFileContainingSymbol(request.file_containing_symbol());
      if (f == nullptr) status = grpc::Status(grpc::StatusCode::NOT_FOUND, "Symbol not found.");
      else addFileWithDependencies(f, &seen, response->mutable_file_descriptor_response());
      break;
    }
    case Request::kFileContainingExtension: {
      const auto& ext = request.file_containing_extension();
      const google::protobuf::Descriptor* type = pool->FindMessageTypeByName(ext.containing_type());
      const google::protobuf::FieldDescriptor* field = type == nullptr ? nullptr : pool->FindExtensionByNumber(type, ext.extension_number());
      if (type == nullptr) status = grpc::Status(grpc::StatusCode::NOT_FOUND, "Type not found.");
      else if (field == nullptr) status = grpc::Status(grpc::StatusCode::NOT_FOUND, "Extension not found.");
      else addFileWithDependencies(field->file(), &seen, response->mutable_file_descriptor_response());
      break;
    }
    case Request::kAllExtensionNumbersOfType: {
      const google::protobuf::Descriptor* type = pool->FindMessageTypeByName(request.all_extension_numbers_of_type());
      if (type == nullptr) {
        status = grpc::Status(grpc::StatusCode::NOT_FOUND, "Type not found.");
        break;
      }
      std::vector<const google::protobuf::FieldDescriptor*> extensions;
      pool->FindAllExtensions(type, &extensions);
      auto* out = response->mutable_all_extension_numbers_response();
      out->set_base_type_name(type->full_name());
      for (const auto* e : extensions) out->add_extension_number(e->number());
      break;
    }
    case Request::kListServices:
      for (const std::string& name : services_) response->mutable_list_services_response()->add_service()->set_name(name);
      break;
    default:
      status = grpc::Status(grpc::StatusCode::UNIMPLEMENTED, "server reflection: unknown request");
  }
  if (!status.ok()) {
    response->mutable_error_response()->set_error_code(static_cast<int32_t>(status.error_code()));
    response->mutable_error_response()->set_error_message(status.error_message());
  }
  response->set_valid_host(request.host());
  *response->mutable_original_request() = request;
}

}  // namespace poise::ikrpc
