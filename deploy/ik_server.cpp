#include "deploy/ik_server.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/inotify.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "actor/policy_wire.h"
#include "common/atomic_file.h"
#include "deploy/ik_client.h"
#include "deploy/raw_unary_service.h"
#include "deploy/reflection_service.h"
#include "proto/dds_transport.h"
#include "proto/ik_service.grpc.pb.h"
#include "proto/wire_convert.h"

namespace poise::ikrpc {

namespace v1 = poise::ik::v1;
using Clock = std::chrono::steady_clock;

namespace {

void logLine(const std::string& s) { std::fprintf(stderr, "[poise-ik-server] %s\n", s.c_str()); }

bool constantTimeEquals(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  const size_t n = std::max(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

uint64_t checksumOf(const std::vector<uint8_t>& bytes) { return fnv1a64(bytes.data(), bytes.size()); }

std::string hex(uint64_t v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "0x%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// DEADLINE_EXCEEDED / CANCELLED when the call should not go on; OK otherwise.
grpc::Status callAlive(grpc::ServerContext* ctx, const std::string& where) {
  if (std::chrono::system_clock::now() >= ctx->deadline())
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline passed " + where);
  if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "call cancelled " + where);
  return grpc::Status::OK;
}

// What the best-answer trailer may hold: gRPC clients refuse metadata over 8 KiB in all by default
// (grpc.max_metadata_size, counted unencoded), and a trailer over the client's limit turns the
// whole call into RESOURCE_EXHAUSTED; the rest leaves room for the status and its message.
constexpr size_t kBestAnswerBudget = 7 * 1024;

void dropPaths(v1::SolveResponse* r) {
  r->clear_trajectory();
  r->clear_hand_path();
  r->clear_zmp_path();
}

// The answer serialized within the budget: whole, else without trajectory, hand and ZMP paths; for
// a batch then only its first results (*note says what was left out). Empty when nothing fits.
std::string bestAnswerBytes(v1::SolveResponse* r, std::string* note) {
  if (r->ByteSizeLong() > kBestAnswerBudget && r->trajectory_size() > 0) {
    dropPaths(r);
    *note = "trajectory left out, over the trailer's " + std::to_string(kBestAnswerBudget) + " bytes";
  }
  return r->ByteSizeLong() <= kBestAnswerBudget ? r->SerializeAsString() : std::string();
}

std::string bestAnswerBytes(v1::SolveBatchResponse* r, std::string* note) {
  if (r->ByteSizeLong() <= kBestAnswerBudget) return r->SerializeAsString();
  for (v1::SolveResponse& one : *r->mutable_results()) dropPaths(&one);
  *note = "trajectories left out, over the trailer's " + std::to_string(kBestAnswerBudget) + " bytes";
  const int n = r->results_size();
  while (r->results_size() > 0 && r->ByteSizeLong() > kBestAnswerBudget) r->mutable_results()->RemoveLast();
  if (r->results_size() < n) *note += "; results of queries[0.." + std::to_string(r->results_size()) + ") only";
  return r->results_size() > 0 ? r->SerializeAsString() : std::string();
}

}  // namespace

Status IkServerConfig::validate() const {
  if (listen.empty()) return invalidArgument("--listen: empty address");
  if (listen.rfind(':') == std::string::npos) return invalidArgument("--listen: expected HOST:PORT, got '" + listen + "'");
  if (tls_cert_file.empty() != tls_key_file.empty()) return invalidArgument("--tls-cert and --tls-key: give both or neither");
  if (threads < 0 || threads > 256) return invalidArgument("--threads: must be in [0, 256]");
  if (max_batch < 1 || max_batch > 100000) return invalidArgument("--max-batch: must be in [1, 100000]");
  if (domain_id > 232) return invalidArgument("--domain: must be in [0, 232]");
  if (policy_watch && policy_path == "none") return invalidArgument("--policy-watch: needs a policy file (--policy)");
  if (follow_any && !follow_training) return invalidArgument("--follow-any: needs --follow-training");
  if (max_reflection_streams < 1 || max_reflection_streams > 10000) return invalidArgument("--max-reflection-streams: must be in [1, 10000]");
  if (reflection_idle.count() < 1 || reflection_idle > std::chrono::hours(24))
    return invalidArgument("--reflection-idle-ms: must be in [1, 86400000]");
  if (!listensOnLoopbackOnly(listen) && (tls_cert_file.empty() || token.empty()) && !insecure)
    return invalidArgument("--listen " + listen + ": an address other than loopback needs TLS (--tls-cert, --tls-key) and a token (--token or " +
                           "--token-file), or --insecure to serve " + (tls_cert_file.empty() ? "plaintext" : "without a token") + " anyway");
  return Status::Ok();
}

bool listensOnLoopbackOnly(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

// The client's deadline as the solver's planning deadline (IkOptions::deadline: it then returns
// its best safe answer), 2 ms early so the answer can still be serialized and sent in time.
std::chrono::steady_clock::time_point solverDeadline(const grpc::ServerContext* ctx) {
  const auto deadline = ctx->deadline();
  if (deadline == std::chrono::system_clock::time_point::max()) return std::chrono::steady_clock::time_point::max();
  const auto left = deadline - std::chrono::system_clock::now() - std::chrono::milliseconds(2);
  return std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(left);
}

class IkServer::Impl {
 public:
  explicit Impl(IkServer* owner) : owner_(owner) {}

  // ---- the gRPC service ----
  // IkService's methods take the request's bytes (RawUnaryService), so that bytes that are no
  // request are INVALID_ARGUMENT naming the type; the token is checked before they are parsed.
  class Service final : public RawUnaryService {
   public:
    explicit Service(Impl* impl)
        : RawUnaryService([impl](grpc::ServerContext* ctx) { return impl->authorize(ctx->client_metadata()); }), impl_(impl) {
      const std::string base = "/" + std::string(v1::IkService::service_full_name()) + "/";
      addUnary<v1::SolveRequest, v1::SolveResponse>(base + "Solve", [this](grpc::ServerContext* ctx, const v1::SolveRequest& req,
                                                                           v1::SolveResponse* resp) { return Solve(ctx, req, resp); });
      addUnary<v1::SolveBatchRequest, v1::SolveBatchResponse>(
          base + "SolveBatch",
          [this](grpc::ServerContext* ctx, const v1::SolveBatchRequest& req, v1::SolveBatchResponse* resp) { return SolveBatch(ctx, req, resp); });
      addUnary<v1::GetModelInfoRequest, v1::GetModelInfoResponse>(
          base + "GetModelInfo",
          [this](grpc::ServerContext*, const v1::GetModelInfoRequest&, v1::GetModelInfoResponse* resp) { return GetModelInfo(resp); });
    }

   private:
    grpc::Status Solve(grpc::ServerContext* ctx, const v1::SolveRequest& req, v1::SolveResponse* resp) {
      if (grpc::Status st = callAlive(ctx, "before solving"); !st.ok()) return st;
      const std::shared_ptr<const ServedSolver> served = impl_->current();
      auto q = queryFromProto(req, *served->solver);
      if (!q.ok()) return toGrpcStatus(q.status());
      q->options.deadline = solverDeadline(ctx);
      bool cut = false;
      const Status st = solveOne(*served, *q, "", resp, &cut);
      if (!st.ok()) return toGrpcStatus(st);
      const grpc::Status done = cut && resp->status() != v1::REACHED
                                    ? grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline passed while solving: " + resp->message())
                                    : callAlive(ctx, "while solving");
      if (done.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) return withBestAnswer(ctx, done, resp);
      return done;
    }

    grpc::Status SolveBatch(grpc::ServerContext* ctx, const v1::SolveBatchRequest& req, v1::SolveBatchResponse* resp) {
      const auto t0 = Clock::now();
      if (const Status st = checkBatchSize(req, impl_->owner_->config_.max_batch); !st.ok()) return toGrpcStatus(st);
      const std::shared_ptr<const ServedSolver> served = impl_->current();
      std::vector<Result<IkQuery>> queries;
      queries.reserve(req.queries_size());
      for (int i = 0; i < req.queries_size(); ++i) {
        queries.push_back(queryFromProto(req.queries(i), *served->solver, "queries[" + std::to_string(i) + "]."));
        if (queries.back().ok()) queries.back()->options.deadline = solverDeadline(ctx);
        if (!queries.back().ok() && !req.continue_on_error()) return toGrpcStatus(queries.back().status());
      }
      // Solve on up to `threads` workers (a batch uses all cores); each takes the next query and
      // checks the deadline first. Answers land in their slots, so the order is the request's.
      const int n = req.queries_size();
      for (int i = 0; i < n; ++i) resp->add_results();
      std::vector<Status> outcome(n);
      std::vector<char> attempted(n, 0), cut(n, 0);  // char, not bool: workers write neighbouring slots
      std::atomic<int> next{0};
      std::atomic<bool> stop{false};
      std::mutex abort_mutex;
      grpc::Status abort = grpc::Status::OK;  // guarded by abort_mutex
      auto work = [&] {
        for (int i = next++; i < n && !stop.load(); i = next++) {
          if (grpc::Status st = callAlive(ctx, "after " + std::to_string(i) + " of " + std::to_string(n) + " queries"); !st.ok()) {
            std::lock_guard<std::mutex> lock(abort_mutex);
            if (abort.ok()) abort = st;
            stop = true;
            return;
          }
          attempted[i] = 1;
          bool c = false;
          outcome[i] = queries[i].ok() ? solveOne(*served, *queries[i], "queries[" + std::to_string(i) + "].", resp->mutable_results(i), &c)
                                       : queries[i].status();
          cut[i] = c;
          if (c && resp->results(i).status() != v1::REACHED) stop = true;  // the call ends DEADLINE_EXCEEDED
          if (!outcome[i].ok() && (!req.continue_on_error() || outcome[i].code() != StatusCode::kInvalidArgument)) stop = true;
        }
      };
      const int workers = std::min(n, impl_->threads_);
      std::vector<std::thread> pool;
      for (int w = 1; w < workers; ++w) pool.emplace_back(work);
      work();
      for (std::thread& t : pool) t.join();
      for (int i = 0; i < n; ++i) {  // the first failure in request order
        if (outcome[i].ok()) continue;
        if (!req.continue_on_error() || outcome[i].code() != StatusCode::kInvalidArgument) return toGrpcStatus(outcome[i]);
        v1::SolveResponse* r = resp->mutable_results(i);
        r->Clear();
        r->set_status(v1::INVALID);
        r->set_message(outcome[i].message());
      }
      resp->set_solve_time_ms(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      int first_cut = -1;
      for (int i = 0; i < n && first_cut < 0; ++i)
        if (cut[i] && resp->results(i).status() != v1::REACHED) first_cut = i;
      grpc::Status done = abort;
      if (done.ok() && first_cut >= 0)
        done = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline passed while solving queries[" + std::to_string(first_cut) + "]: " +
                                                                     resp->results(first_cut).message());
      if (done.ok()) done = callAlive(ctx, "after the batch");
      if (done.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) return done;
      for (int i = 0; i < n; ++i) {
        if (attempted[i]) continue;
        v1::SolveResponse* r = resp->mutable_results(i);
        r->set_status(queries[i].ok() ? v1::SOLVE_STATUS_UNSPECIFIED : v1::INVALID);
        r->set_message(queries[i].ok() ? "not solved: the deadline passed first" : queries[i].status().message());
      }
      return withBestAnswer(ctx, done, resp);
    }

    grpc::Status GetModelInfo(v1::GetModelInfoResponse* resp) {
      const std::shared_ptr<const ServedSolver> served = impl_->current();
      modelInfoToProto(*served->solver, impl_->env_, served->policy, impl_->owner_->config_.max_batch, impl_->reloads_.load(), resp);
      return grpc::Status::OK;
    }

    // Solves one validated query; a solver error (e.g. a start that is not statically stable)
    // comes back with the batch prefix. *cut: the solver stopped at its deadline.
    static Status solveOne(const ServedSolver& served, const IkQuery& q, const std::string& prefix, v1::SolveResponse* out, bool* cut) {
      const auto t0 = Clock::now();
      auto sol = served.solver->solve(q.hand, q.q_start, q.p_W_goal, q.options);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (!sol.ok()) return Status(sol.status().code(), prefix + sol.status().message());
      solutionToProto(*sol, *served.solver, q, ms, out);
      *cut = sol->stopped_at_deadline;
      return Status::Ok();
    }

    // `status` (DEADLINE_EXCEEDED) with the answer so far in the binary trailer kBestAnswerTrailer;
    // the message says where it is and what had to be left out.
    template <class Response>
    static grpc::Status withBestAnswer(grpc::ServerContext* ctx, const grpc::Status& status, Response* answer) {
      std::string note;
      const std::string bytes = bestAnswerBytes(answer, &note);
      if (bytes.empty()) return grpc::Status(status.error_code(), status.error_message() + " (no answer: none fits the trailer)");
      ctx->AddTrailingMetadata(kBestAnswerTrailer, bytes);
      return grpc::Status(status.error_code(), status.error_message() + " (best safe answer in trailer " + kBestAnswerTrailer +
                                                   (note.empty() ? "" : "; " + note) + ")");
    }
    Impl* impl_;
  };

  grpc::Status authorize(const std::multimap<grpc::string_ref, grpc::string_ref>& md) const {
    const std::string& token = owner_->config_.token;
    if (token.empty()) return grpc::Status::OK;
    const auto it = md.find("authorization");
    if (it == md.end())
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing authorization metadata (expected 'Bearer <token>')");
    const std::string got(it->second.data(), it->second.size());
    // "Bearer" SP token; the scheme is case-insensitive (RFC 7235 section 2.1).
    const size_t space = got.find(' ');
    std::string scheme = got.substr(0, space);
    for (char& c : scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    size_t begin = space == std::string::npos ? got.size() : got.find_first_not_of(' ', space);
    if (begin == std::string::npos) begin = got.size();
    const std::string presented = got.substr(begin);
    if (scheme != "bearer") return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "authorization: expected the Bearer scheme");
    if (!constantTimeEquals(presented, token)) return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "wrong bearer token");
    return grpc::Status::OK;
  }

  std::shared_ptr<const ServedSolver> current() const {
    std::lock_guard<std::mutex> lock(served_mutex_);
    return served_;
  }

  // When a new policy may replace the served one of its hand.
  enum class Take {
    kAlways,            // a file the user named (--policy, --policy-watch)
    kNewer,             // a higher version (offerPolicy; --follow-any after its first weights)
    kNewerSameLineage,  // also the served policy's lineage (--follow-training)
  };

  // How `offered` differs from `served` in lineage, empty when it does not. The wire fingerprint
  // has already matched the robot, state layout and sizes; preset and residual mode say which kind
  // of training made the weights, so that a run of another kind cannot replace the served policy.
  static std::string lineageDifference(const PolicyMeta& served, const PolicyMeta& offered) {
    std::string d;
    auto compare = [&](const std::string& what, const std::string& a, const std::string& b) {
      if (a != b) d += (d.empty() ? "" : ", ") + what + " '" + b + "' (served '" + a + "')";
    };
    compare("preset", served.preset, offered.preset);
    compare("residual", served.residual, offered.residual);
    return d;
  }

  // Builds a solver with `policy` replacing the one for its hand and publishes it. A policy that
  // `take` does not allow is kFailedPrecondition, *kind saying why ("not newer", "another lineage").
  Status install(Policy policy, const std::string& source, uint64_t checksum, Take take, std::string* kind = nullptr) {
    std::lock_guard<std::mutex> lock(reload_mutex_);
    const std::string hand = policy.meta().hand;
    auto it = policies_.find(hand);
    if (take != Take::kAlways && it != policies_.end()) {
      const PolicyMeta& served = it->second.meta();
      const std::string served_text = "the served policy of hand '" + hand + "' (version " + std::to_string(served.version) + ")";
      const std::string difference = take == Take::kNewerSameLineage ? lineageDifference(served, policy.meta()) : "";
      if (!difference.empty()) {
        if (kind) *kind = "another lineage";
        return Status(StatusCode::kFailedPrecondition, "another lineage than " + served_text + ": " + difference +
                                                           " (--follow-any takes any lineage)");
      }
      if (served.version >= policy.meta().version) {
        if (kind) *kind = "not newer";
        return Status(StatusCode::kFailedPrecondition,
                      "not newer than " + served_text +
                          (take == Take::kNewerSameLineage ? "; a new learner counts its updates from 0 (--follow-any takes a new run's weights)" : ""));
      }
    }
    std::map<std::string, Policy> next = policies_;
    next.insert_or_assign(hand, policy);
    std::vector<Policy> list;
    for (const auto& [h, p] : next) list.push_back(p);
    auto solver = IkSolver::create(model_, env_, std::move(list));
    if (!solver.ok()) return solver.status().withContext(source);
    auto served = std::make_shared<ServedSolver>();
    served->solver = std::shared_ptr<const IkSolver>(std::move(solver).value());
    served->policy.present = true;
    served->policy.meta = policy.meta();
    served->policy.wire_fingerprint = wire::wireFingerprintOf(policy.meta());
    served->policy.checksum = checksum;
    served->policy.source = source;
    policies_ = std::move(next);
    {
      std::lock_guard<std::mutex> s(served_mutex_);
      served_ = std::move(served);
    }
    return Status::Ok();
  }

  Status reloadFile() {
    const std::string& path = policy_path_;
    auto text = readWholeFile(path);
    if (!text.ok()) return text.status();
    const std::vector<uint8_t> bytes(text->begin(), text->end());
    const uint64_t sum = checksumOf(bytes);
    if (sum == current()->policy.checksum) return Status::Ok();  // same content (e.g. touched)
    auto p = decodePolicy(bytes, path, model_->fingerprint);
    if (!p.ok()) return p.status();
    const uint64_t version = p->meta().version;
    POISE_RETURN_IF_ERROR(install(std::move(p).value(), path, sum, Take::kAlways));
    ++reloads_;
    logLine("policy reloaded from " + path + ": version " + std::to_string(version) + ", checksum " + hex(sum));
    return Status::Ok();
  }

  void watchLoop() {
    const std::filesystem::path file = std::filesystem::absolute(policy_path_);
    const std::string dir = file.parent_path().string(), name = file.filename().string();
    const int in = ::inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
    if (in < 0 || ::inotify_add_watch(in, dir.c_str(), IN_CLOSE_WRITE | IN_MOVED_TO) < 0) {
      logLine("--policy-watch: cannot watch " + dir + ": " + std::strerror(errno) + "; hot reload from the file is off");
      if (in >= 0) ::close(in);
      return;
    }
    alignas(inotify_event) char buf[8192];
    while (!stopping_.load()) {
      pollfd fds[2] = {{in, POLLIN, 0}, {stop_fd_, POLLIN, 0}};
      if (::poll(fds, 2, 1000) <= 0 || (fds[1].revents & POLLIN)) continue;
      bool ours = false;
      for (;;) {
        const ssize_t n = ::read(in, buf, sizeof(buf));
        if (n <= 0) break;
        for (ssize_t off = 0; off < n;) {
          const auto* ev = reinterpret_cast<const inotify_event*>(buf + off);
          if (ev->len > 0 && name == ev->name) ours = true;
          off += static_cast<ssize_t>(sizeof(inotify_event) + ev->len);
        }
      }
      if (!ours) continue;
      const Status st = reloadFile();
      if (!st.ok())
        logLine("new policy file rejected, still serving version " + std::to_string(current()->policy.meta.version) + ": " + st.message());
    }
    ::close(in);
  }

  // Which of this robot's state layouts a foreign fingerprint stands for: the usual cause of a
  // rejection is a policy file of another layout than the learner's (extended vs guarded).
  std::string layoutHint(uint64_t fingerprint, const std::string& served_layout) const {
    const int n = model_->numActuated();
    for (const std::string layout : {"paper", "extended", "guarded"}) {
      if (wire::wireFingerprint(model_->fingerprint, layout, ReachEnv::stateSizeFor(layout, n), n) != fingerprint) continue;
      return "; the weights are for the '" + layout + "' state layout, the served policy's is '" + served_layout +
             "': serve a policy of the learner's layout (" +
             (layout == "guarded" ? "for a `fast` run models/poise_fast_residual_policy.bin, or the run's own policy.bin)"
                                  : "the run's own policy.bin)");
    }
    return "";
  }

  void ddsLoop() {
    const int n = model_->numActuated();
    const std::string source = "dds weights topic (domain " + std::to_string(owner_->config_.domain_id) + ")";
    std::map<std::string, uint64_t> rejected, not_taken;
    const std::function<void(const poise_wire_PolicyWeights&)> on_weights = [&](const poise_wire_PolicyWeights& msg) {
      const std::shared_ptr<const ServedSolver> cur = current();
      const std::string layout = cur->policy.present ? cur->policy.meta.state_layout : env_.state;
      const int state_size = ReachEnv::stateSizeFor(layout, n);
      const uint64_t fp = wire::wireFingerprint(model_->fingerprint, layout, state_size, n);
      auto p = wire::policyFromWire(msg, fp, model_->fingerprint, state_size, n);
      if (!p.ok()) {
        const std::string reason = wire::rejectionReason(p.status());
        const uint64_t k = ++rejected[reason];
        if (k <= 5 || k % 100 == 0)
          logLine("rejected weights (" + std::to_string(k) + " so far for " + reason + "): " + p.status().message() +
                  (reason == "PolicyWeights.fingerprint" ? layoutHint(msg.fingerprint, layout) : ""));
        return;
      }
      const uint64_t version = p->meta().version;
      const uint64_t sum = checksumOf(encodePolicy(*p));
      if (cur->policy.present && cur->policy.meta.version == version && cur->policy.checksum == sum) return;  // the same weights again
      // --follow-training: newer weights of the served lineage only, so a new learner's untrained
      // first weights (version 0) never replace a trained policy. --follow-any: the first weights
      // from the topic whatever their version and lineage (a new run), then newer ones.
      const bool from_topic = cur->policy.present && cur->policy.source == source;
      const Take take = owner_->config_.follow_any ? (from_topic ? Take::kNewer : Take::kAlways) : Take::kNewerSameLineage;
      std::string kind;
      const Status st = install(std::move(p).value(), source, sum, take, &kind);
      if (st.ok()) {
        ++reloads_;
        logLine("policy weights version " + std::to_string(version) + " taken from the DDS weights topic");
        return;
      }
      if (st.code() == StatusCode::kFailedPrecondition) {
        const uint64_t k = ++not_taken[kind];
        if (k <= 5 || k % 100 == 0)
          logLine("weights version " + std::to_string(version) + " not taken (" + kind + ", " + std::to_string(k) + " so far): " + st.message());
        return;
      }
      const uint64_t k = ++rejected[wire::rejectionReason(st)];
      if (k <= 5 || k % 100 == 0)
        logLine("rejected weights (" + std::to_string(k) + " so far for " + wire::rejectionReason(st) + "): " + st.message());
    };
    while (!stopping_.load()) {
      auto got = reader_->takeEach<poise_wire_PolicyWeights>(std::chrono::milliseconds(200), 4, on_weights);
      if (!got.ok()) {
        logLine("weights reader failed, following training stops: " + got.status().message());
        return;
      }
    }
  }

  IkServer* owner_;
  RobotModelPtr model_;
  EnvConfig env_;
  std::string policy_path_;  // resolved; empty when none
  mutable std::mutex served_mutex_;
  std::shared_ptr<const ServedSolver> served_;  // guarded by served_mutex_
  std::mutex reload_mutex_;
  std::map<std::string, Policy> policies_;      // guarded by reload_mutex_
  std::atomic<uint64_t> reloads_{0};

  std::unique_ptr<Service> service_;
  std::unique_ptr<ReflectionService> reflection_;  // declared before server_: it outlives the server
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  int threads_ = 1;  // serving threads, also the workers of one batch
  std::atomic<bool> stopping_{false};
  bool started_ = false, stopped_ = false;
  int stop_fd_ = -1;
  std::thread watch_thread_, dds_thread_;
  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Reader> reader_;
};

IkServer::IkServer(IkServerConfig config) : config_(std::move(config)), impl_(std::make_unique<Impl>(this)) {}

IkServer::~IkServer() { shutdown(); }

Result<std::unique_ptr<IkServer>> IkServer::create(IkServerConfig config) {
  POISE_RETURN_IF_ERROR(config.validate());
  std::unique_ptr<IkServer> s(new IkServer(config));
  Impl& im = *s->impl_;
  const std::string robot = config.robot_path.empty() ? defaultRobotConfigPath() : config.robot_path;
  auto model = loadRobotModel(robot);
  if (!model.ok()) return model.status().withContext("--robot");
  im.model_ = *model;
  im.policy_path_ = config.policy_path.empty() ? modelsDir() + "/poise_fast_policy.bin" : (config.policy_path == "none" ? "" : config.policy_path);
  if (im.policy_path_.empty()) {
    auto solver = IkSolver::create(im.model_, im.env_, {});
    if (!solver.ok()) return solver.status();
    auto served = std::make_shared<ServedSolver>();
    served->solver = std::shared_ptr<const IkSolver>(std::move(solver).value());
    im.served_ = std::move(served);
  } else {
    auto text = readWholeFile(im.policy_path_);
    if (!text.ok()) return text.status().withContext("--policy");
    const std::vector<uint8_t> bytes(text->begin(), text->end());
    auto p = decodePolicy(bytes, im.policy_path_, im.model_->fingerprint);
    if (!p.ok())
      return p.status().withContext("--policy (robot '" + im.model_->name + "', " + im.model_->config_path + ", fingerprint " +
                                    fingerprintHex(im.model_->fingerprint) + ")");
    POISE_RETURN_IF_ERROR(im.install(std::move(p).value(), im.policy_path_, checksumOf(bytes), Impl::Take::kAlways).withContext("--policy"));
  }
  return s;
}

Status IkServer::start() {
  Impl& im = *impl_;
  if (im.started_) return Status(StatusCode::kFailedPrecondition, "IkServer: already started");
  im.started_ = true;
  if (!listensOnLoopbackOnly(config_.listen) && (config_.tls_cert_file.empty() || config_.token.empty()))
    logLine("warning: --insecure: serving " + config_.listen + (config_.tls_cert_file.empty() ? " in plaintext" : "") +
            (config_.token.empty() ? " without a token" : "") + ": anyone who reaches this address can call it");
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (!config_.tls_cert_file.empty()) {
    auto cert = readWholeFile(config_.tls_cert_file);
    if (!cert.ok()) return cert.status().withContext("--tls-cert");
    auto key = readWholeFile(config_.tls_key_file);
    if (!key.ok()) return key.status().withContext("--tls-key");
    if (cert->find("-----BEGIN CERTIFICATE-----") == std::string::npos)
      return invalidArgument("--tls-cert: " + config_.tls_cert_file + " holds no PEM certificate");
    if (key->find("PRIVATE KEY-----") == std::string::npos) return invalidArgument("--tls-key: " + config_.tls_key_file + " holds no PEM private key");
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    creds = grpc::SslServerCredentials(ssl);
  } else {
    creds = grpc::InsecureServerCredentials();
  }
  // Health: gRPC's default service, a callback service (a Watch holds no serving thread).
  grpc::EnableDefaultHealthCheckService(true);
  const int threads = config_.threads > 0 ? config_.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  im.threads_ = threads;
  im.service_ = std::make_unique<Impl::Service>(&im);
  // Reflection on the callback API with a cap and an idle limit (deploy/reflection_service.h):
  // grpc++_reflection's sync streams each held a serving thread, and idle ones starved Solve.
  ReflectionLimits limits;
  limits.max_streams = config_.max_reflection_streams;
  limits.idle = config_.reflection_idle;
  im.reflection_ = std::make_unique<ReflectionService>(
      std::vector<std::string>{v1::IkService::service_full_name(), "grpc.health.v1.Health", "grpc.reflection.v1alpha.ServerReflection"}, limits,
      [&im](const grpc::CallbackServerContext& ctx) { return im.authorize(ctx.client_metadata()); }, logLine);
  grpc::ServerBuilder b;
  b.AddListeningPort(config_.listen, creds, &im.port_);
  // The port is this server's alone: with SO_REUSEPORT (gRPC's default) a second server on it
  // started too and the kernel spread the connections between both, so a client got answers from
  // either, alternately (another policy, another version).
  b.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  b.RegisterService(im.service_.get());
  b.RegisterService(im.reflection_.get());
  b.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::NUM_CQS, threads);
  b.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MIN_POLLERS, 1);
  // Idle pollers kept per queue: with gRPC's default (2) a thread is created and destroyed around
  // almost every call under concurrent load (server CPU per solve 1.14 ms -> 0.82 ms with more).
  constexpr int kMaxPollers = 8;
  b.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MAX_POLLERS, kMaxPollers);
  // The pollers wake this often to notice a shutdown (the default, 1 s, delays every exit by ~1 s).
  b.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::CQ_TIMEOUT_MSEC, 100);
  // The sync server runs each call on a thread of its own; the quota bounds them. When it is
  // reached, new calls get RESOURCE_EXHAUSTED ("Server Threadpool Exhausted") instead of queueing:
  // 4 * threads + 8 rejected calls with 8 concurrent clients on 2 cores. Idle pollers count too.
  // Only the unary IkService calls run here: the streams (reflection, health watches) are
  // callback services, so they cannot take these threads.
  grpc::ResourceQuota quota("poise-ik-server");
  quota.SetMaxThreads(64 + threads * (kMaxPollers + 8));
  b.SetResourceQuota(quota);
  im.server_ = b.BuildAndStart();
  if (!im.server_ || im.port_ == 0) {
    im.server_.reset();
    return Status(StatusCode::kUnavailable, "--listen: cannot bind " + config_.listen + " (another process on that port, or not an address of this host)");
  }
  if (auto* health = im.server_->GetHealthCheckService()) {
    health->SetServingStatus(true);
    health->SetServingStatus(v1::IkService::service_full_name(), true);
  }
  im.stop_fd_ = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (config_.policy_watch) im.watch_thread_ = std::thread([&im] { im.watchLoop(); });
  if (config_.follow_training) {
    auto participant = dds::Participant::create(config_.domain_id, config_.network);
    if (!participant.ok()) return participant.status().withContext("--follow-training");
    im.participant_ = std::move(participant).value();
    auto reader = dds::Reader::create<poise_wire_PolicyWeights>(*im.participant_);
    if (!reader.ok()) return reader.status().withContext("--follow-training");
    im.reader_ = std::move(reader).value();
    im.dds_thread_ = std::thread([&im] { im.ddsLoop(); });
  }
  return Status::Ok();
}

int IkServer::port() const { return impl_->port_; }

void IkServer::shutdown(std::chrono::milliseconds grace) {
  Impl& im = *impl_;
  if (!im.started_ || im.stopped_) return;
  im.stopped_ = true;
  im.stopping_ = true;
  if (im.reflection_) im.reflection_->shutdown();  // idle streams would hold the shutdown to its grace
  if (im.server_) {
    if (auto* health = im.server_->GetHealthCheckService()) health->Shutdown();
    im.server_->Shutdown(std::chrono::system_clock::now() + grace);
  }
  if (im.stop_fd_ >= 0) {
    const uint64_t one = 1;
    if (::write(im.stop_fd_, &one, sizeof(one)) < 0) { /* the 1 s poll timeout still ends the loop */ }
  }
  if (im.reader_) im.reader_->cancel();
  if (im.watch_thread_.joinable()) im.watch_thread_.join();
  if (im.dds_thread_.joinable()) im.dds_thread_.join();
  if (im.server_) im.server_->Wait();
  im.reader_.reset();
  im.participant_.reset();
  if (im.stop_fd_ >= 0) ::close(im.stop_fd_);
  im.stop_fd_ = -1;
}

std::shared_ptr<const ServedSolver> IkServer::current() const { return impl_->current(); }
uint64_t IkServer::reloads() const { return impl_->reloads_.load(); }

Status IkServer::reloadPolicyFile() {
  if (impl_->policy_path_.empty()) return Status(StatusCode::kFailedPrecondition, "no policy file is being served");
  return impl_->reloadFile();
}

Status IkServer::offerPolicy(Policy policy, const std::string& source) {
  const uint64_t sum = checksumOf(encodePolicy(policy));
  POISE_RETURN_IF_ERROR(impl_->install(std::move(policy), source, sum, Impl::Take::kNewer));
  ++impl_->reloads_;
  return Status::Ok();
}

}  // namespace poise::ikrpc
