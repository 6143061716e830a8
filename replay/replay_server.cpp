#include "replay/replay_server.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <nlohmann/json.hpp>

#include "common/atomic_file.h"
#include "common/periodic.h"
#include "proto/heartbeat.h"

namespace poise {
namespace {

using Clock = std::chrono::steady_clock;

// The streams' positions inside a snapshot (ReplayBuffer's extra bytes), little-endian:
// u32 format (1), u32 count, then per stream u32 actor_id, u64 incarnation, u64 next batch,
// u64 rows, u64 batches lost for good.
constexpr uint32_t kStreamsFormat = 1;
constexpr size_t kStreamRecordBytes = 4 + 8 * 4;

template <typename T>
void put(std::string* out, T v) {
  out->append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <typename T>
T get(const std::string& in, size_t* at) {
  T v;
  std::memcpy(&v, in.data() + *at, sizeof v);
  *at += sizeof v;
  return v;
}

uint64_t randomInstance() {
  std::random_device rd;
  return (static_cast<uint64_t>(rd()) << 32) ^ rd() ^ static_cast<uint64_t>(unixTimeMs());
}

}  // namespace

void ReplayServerConfig::bind(ConfigBinder& b, const std::string& p) {
  b.bind(p + "snapshot_path", &snapshot_path);
  b.bind(p + "snapshot_every_s", &snapshot_every_s);
  b.bind(p + "stats_path", &stats_path);
  b.bind(p + "stats_every_s", &stats_every_s);
  b.bind(p + "take_max", &take_max);
  b.bind(p + "start_empty_on_bad_snapshot", &start_empty_on_bad_snapshot);
  rate.bind(b);
}

Status ReplayServerConfig::validate() const {
  if (domain_id > 232) return invalidArgument("server.domain: must be in [0, 232]");
  if (!(stats_every_s > 0)) return invalidArgument("server.stats_every_s: must be > 0");
  if (take_max <= 0) return invalidArgument("server.take_max: must be > 0");
  POISE_RETURN_IF_ERROR(rate.validate());
  if (rate.samples_per_insert < 0) return invalidArgument("rate.samples_per_insert: must be >= 0 (0 = off)");
  return Status::Ok();
}

Result<std::unique_ptr<ReplayServer>> ReplayServer::create(RobotModelPtr model, EnvConfig env, ReplayConfig replay,
                                                           ReplayServerConfig server) {
  POISE_RETURN_IF_ERROR(env.validate());
  POISE_RETURN_IF_ERROR(replay.validate());
  POISE_RETURN_IF_ERROR(server.validate());
  if (replay.her_fraction > 0) POISE_RETURN_IF_ERROR(ReachEnv::checkRelabeling(env));
  std::unique_ptr<ReplayServer> s(new ReplayServer());
  const int A = model->numActuated();
  const int S = ReachEnv::stateSizeFor(env.state, A);
  s->model_ = model;
  s->env_ = env;
  s->config_ = server;
  s->shape_.dims = ReplayDims{S, A, 3};
  s->shape_.fingerprint = wire::wireFingerprint(model->fingerprint, env.state, S, A);
  GoalRelabeler relabel = nullptr;
  if (replay.her_fraction > 0)
    relabel = [env, A](float* st, float* s2, float* r, float* term, const float* goal, bool safe) {
      ReachEnv::relabelGoal(env, A, st, s2, r, term, goal, safe);
    };
  s->relabel_ = relabel;
  auto buffer = ReplayBuffer::create(s->shape_.dims, replay, relabel);
  if (!buffer.ok()) return buffer.status();
  s->buffer_ = std::move(buffer).value();
  s->limiter_ = std::make_unique<RateLimiter>(server.rate);
  if (server.rate.samples_per_insert > 0) s->config_.take_max = std::min(server.take_max, 4);
  s->replay_instance_ = randomInstance();
  return s;
}

ReplayServer::~ReplayServer() { (void)stop(); }

Status ReplayServer::start() {
  if (started_.exchange(true)) return Status(StatusCode::kFailedPrecondition, "ReplayServer: already started");
  started_at_ = Clock::now();
  if (Status restored = restoreSnapshot(); !restored.ok()) {
    started_ = false;  // stop() then writes nothing: no snapshot over the path, no stats
    return restored;
  }
  auto participant = dds::Participant::create(config_.domain_id, config_.network);
  if (!participant.ok()) return participant.status();
  participant_ = std::move(participant).value();
  auto reader = dds::Reader::create<poise_wire_TransitionBatch>(*participant_);
  if (!reader.ok()) return reader.status();
  reader_ = std::move(reader).value();
  auto hb = dds::Writer::create<poise_wire_Heartbeat>(*participant_);
  if (!hb.ok()) return hb.status();
  heartbeat_writer_ = std::move(hb).value();
  auto requests = dds::Reader::create<poise_wire_SampleRequest>(*participant_);
  if (!requests.ok()) return requests.status();
  request_reader_ = std::move(requests).value();
  auto replies = dds::Writer::create<poise_wire_SampleReply>(*participant_);
  if (!replies.ok()) return replies.status();
  reply_writer_ = std::move(replies).value();
  auto priorities = dds::Reader::create<poise_wire_PriorityUpdate>(*participant_);
  if (!priorities.ok()) return priorities.status();
  priority_reader_ = std::move(priorities).value();
  auto flow = dds::Writer::create<poise_wire_FlowControl>(*participant_);
  if (!flow.ok()) return flow.status();
  flow_writer_ = std::move(flow).value();

  receive_thread_ = std::thread([this] { receiveLoop(); });
  sample_thread_ = std::thread([this] { sampleLoop(); });
  snapshot_thread_ = std::thread([this] { snapshotLoop(); });
  stats_thread_ = std::thread([this] { statsLoop(); });
  flow_thread_ = std::thread([this] { flowLoop(); });
  return Status::Ok();
}

Status ReplayServer::stop() {
  if (!started_.load() || stopped_.exchange(true)) return Status::Ok();
  {
    std::lock_guard<std::mutex> lock(wake_mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  limiter_->cancel();  // the receive thread leaves its wait, drains the reader and exits
  if (request_reader_) request_reader_->cancel();
  if (priority_reader_) priority_reader_->cancel();
  for (std::thread* t : {&receive_thread_, &sample_thread_, &snapshot_thread_, &stats_thread_, &flow_thread_})
    if (t->joinable()) t->join();
  Status final_snapshot = Status::Ok();
  if (!config_.snapshot_path.empty()) {
    final_snapshot = writeSnapshot();
    if (!final_snapshot.ok()) std::fprintf(stderr, "[poise-replay] final snapshot failed: %s\n", final_snapshot.message().c_str());
  }
  writeStats();
  heartbeat_writer_.reset();
  flow_writer_.reset();
  reply_writer_.reset();
  request_reader_.reset();
  priority_reader_.reset();
  reader_.reset();
  participant_.reset();
  return final_snapshot.withContext("final snapshot");
}

Status ReplayServer::restoreSnapshot() {
  if (config_.snapshot_path.empty() || !std::filesystem::exists(config_.snapshot_path)) return Status::Ok();
  std::string extra;
  Status st = buffer_->load(config_.snapshot_path, &extra);
  if (st.ok()) st = decodeStreams(extra).withContext(config_.snapshot_path);
  if (st.ok()) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    restored_rows_ = buffer_->size();
    // The rows sampled since the snapshot were served to the learner (it trained on them) though
    // the snapshot does not count them; the rows received since then come again as re-sends and
    // count as inserts. Without the newer sampled count a restart would grant those samples twice.
    const uint64_t sampled_since = readSampledCount();
    limiter_->restore(buffer_->inserted(), std::max<uint64_t>(buffer_->sampled(), sampled_since));
    restored_sampled_ = std::max<uint64_t>(buffer_->sampled(), sampled_since);
    std::fprintf(stderr, "[poise-replay] restored %zu transitions and %zu actor streams from %s\n", buffer_->size(), streams_.size(),
                 config_.snapshot_path.c_str());
    return Status::Ok();
  }
  // Never overwritten: the next snapshot would replace it with whatever this run holds.
  const std::string aside = config_.snapshot_path + ".bad-" + std::to_string(unixTimeMs());
  std::error_code ec;
  std::filesystem::rename(config_.snapshot_path, aside, ec);
  const std::string kept = ec ? "left in place (cannot rename it to " + aside + ": " + ec.message() + ")" : "kept as " + aside;
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    restore_error_ = st.message();
    if (!ec) snapshot_kept_aside_ = aside;
  }
  if (ec || !config_.start_empty_on_bad_snapshot)
    return Status(st.code() == StatusCode::kInvalidArgument ? StatusCode::kInvalidArgument : StatusCode::kDataLoss,
                  "snapshot not restored: " + st.message() + "; the file is " + kept +
                      (ec ? "" : "; restart with --set server.start_empty_on_bad_snapshot=true to start empty"));
  // load() leaves the buffer unchanged on error, but a bad stream table may follow a good load.
  auto fresh = ReplayBuffer::create(buffer_->dims(), buffer_->config(), relabel_);
  if (!fresh.ok()) return fresh.status();
  buffer_ = std::move(fresh).value();
  std::fprintf(stderr, "[poise-replay] snapshot not restored (%s); the file is %s; starting empty as told\n", st.message().c_str(),
               kept.c_str());
  std::lock_guard<std::mutex> lock(streams_mutex_);
  streams_.clear();
  restored_per_actor_.clear();
  return Status::Ok();
}

std::string ReplayServer::encodeStreams() const {
  std::string out;
  put<uint32_t>(&out, kStreamsFormat);
  put<uint32_t>(&out, static_cast<uint32_t>(streams_.size()));
  for (const auto& [key, st] : streams_) {
    put<uint32_t>(&out, key.first);
    put<uint64_t>(&out, key.second);
    put<uint64_t>(&out, st.in_buffer);
    put<uint64_t>(&out, st.rows_in_buffer);
    put<uint64_t>(&out, st.lost);
  }
  return out;
}

Status ReplayServer::decodeStreams(const std::string& bytes) {
  std::map<StreamKey, Stream> streams;
  std::map<uint32_t, uint64_t> restored;
  if (!bytes.empty()) {
    if (bytes.size() < 8) return dataLoss("streams: truncated (" + std::to_string(bytes.size()) + " bytes)");
    size_t at = 0;
    const uint32_t format = get<uint32_t>(bytes, &at), count = get<uint32_t>(bytes, &at);
    if (format != kStreamsFormat) return invalidArgument("streams.format: file has " + std::to_string(format) + ", this build reads 1");
    if (bytes.size() != 8 + size_t{count} * kStreamRecordBytes)
      return dataLoss("streams: " + std::to_string(count) + " streams need " + std::to_string(8 + size_t{count} * kStreamRecordBytes) +
                      " bytes, got " + std::to_string(bytes.size()));
    for (uint32_t i = 0; i < count; ++i) {
      const uint32_t actor = get<uint32_t>(bytes, &at);
      const uint64_t incarnation = get<uint64_t>(bytes, &at);
      Stream st;
      st.expected = st.in_buffer = st.durable = get<uint64_t>(bytes, &at);
      st.rows_taken = st.rows_in_buffer = get<uint64_t>(bytes, &at);
      st.lost = get<uint64_t>(bytes, &at);
      st.last_seen = Clock::now();
      restored[actor] += st.rows_taken;
      streams[{actor, incarnation}] = st;
    }
  }
  std::lock_guard<std::mutex> lock(streams_mutex_);
  streams_ = std::move(streams);
  restored_per_actor_ = std::move(restored);
  return Status::Ok();
}

void ReplayServer::fail(const Status& s) {
  std::fprintf(stderr, "[poise-replay] error: %s\n", s.message().c_str());
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    error_ = s.message();
  }
  failed_ = true;
}

void ReplayServer::receiveLoop() {
  const std::function<void(const poise_wire_TransitionBatch&)> handle = [this](const poise_wire_TransitionBatch& m) { onBatch(m); };
  while (!stopping_.load()) {
    insertStaged();
    if (stagedRows() >= kMaxStagedRows) {
      // Actors are ignoring flow control: stop taking, so DDS blocks their writes.
      const Status admit = limiter_->awaitInsert(std::chrono::milliseconds(100));
      if (admit.code() == StatusCode::kCancelled) break;
      continue;
    }
    // Poll while rows wait for the limiter (so they go in as soon as it admits them).
    const auto wait = staged_.empty() ? std::chrono::milliseconds(100) : std::chrono::milliseconds(5);
    auto n = reader_->takeEach<poise_wire_TransitionBatch>(wait, config_.take_max, handle);
    if (!n.ok()) {
      fail(n.status());
      return;
    }
    if (!staged_.empty() && n.value() == 0) (void)limiter_->awaitInsert(std::chrono::milliseconds(5));
  }
  // Stopping: whatever reached this process is kept (the final snapshot holds it), including
  // batches still in the reader's cache (the reader is not cancelled for this reason).
  limiter_->openInserts();
  for (;;) {
    auto n = reader_->takeEach<poise_wire_TransitionBatch>(std::chrono::milliseconds(0), config_.take_max, handle);
    if (!n.ok() || n.value() == 0) break;
  }
  insertStaged();
}

uint64_t ReplayServer::stagedRows() const {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  return staged_rows_;
}

void ReplayServer::insertStaged() {
  while (!staged_.empty() && limiter_->canInsert()) {
    const StagedBatch& b = staged_.front();
    insert_views_.clear();
    for (int i = 0; i < b.rows.count; ++i) insert_views_.push_back(b.rows.view(i, b.stream.first));
    // The stream's position moves with its rows, under the buffer's lock: a snapshot holds both or neither.
    buffer_->insertAll(insert_views_, [&] {
      std::lock_guard<std::mutex> lock(streams_mutex_);
      Stream& st = streams_[b.stream];
      st.in_buffer = b.sequence_number + 1;
      st.rows_in_buffer += static_cast<uint64_t>(b.rows.count);
    });
    limiter_->inserted(b.rows.count);
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      staged_rows_ -= static_cast<uint64_t>(b.rows.count);
    }
    staged_.pop_front();
  }
}

void ReplayServer::flowLoop() {
  uint64_t seen = limiter_->changes(), sequence_number = 0;
  int last_admit = -1;
  auto last_sent = Clock::now();
  while (!stopping_.load()) {
    seen = limiter_->awaitChange(seen, std::chrono::milliseconds(50));
    if (stopping_.load()) break;
    // Before warm-up, with the ratio off, or while draining, everything is admitted.
    const int admit = !limiter_->ratioActive() || (limiter_->canInsert() && stagedRows() == 0) ? 1 : 0;
    const auto now = Clock::now();
    const bool nack = streams_changed_.exchange(false);
    if (!nack && admit == last_admit && now - last_sent < std::chrono::milliseconds(200)) continue;
    wire::FlowInfo info;
    info.sequence_number = sequence_number++;
    info.admit = admit == 1;
    info.inserted = limiter_->stats().inserted;
    info.replay_instance = replay_instance_;
    {
      // The acknowledgements: streams heard from (or restored) in the last two minutes.
      std::lock_guard<std::mutex> lock(streams_mutex_);
      for (const auto& [key, st] : streams_) {
        if (info.stream_actor_ids.size() >= wire::kMaxFlowStreams) break;
        if (now - st.last_seen > std::chrono::minutes(2)) continue;
        info.addStream(key.first, key.second, st.expected, std::min(st.durable, st.expected), st.nacks);
      }
    }
    poise_wire_FlowControl msg;
    wire::flowToWire(info, shape_.fingerprint, &msg);
    const Status st = flow_writer_->write(&msg);
    if (!st.ok()) {
      std::fprintf(stderr, "[poise-replay] flow control: %s\n", st.message().c_str());
      continue;
    }
    last_admit = admit;
    last_sent = now;
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++flow_messages_;
  }
}

void ReplayServer::sampleLoop() {
  const std::function<void(const poise_wire_SampleRequest&)> handle = [this](const poise_wire_SampleRequest& m) {
    onSampleRequest(m);
  };
  const std::function<void(const poise_wire_PriorityUpdate&)> on_priorities = [this](const poise_wire_PriorityUpdate& m) {
    const Status st = wire::prioritiesFromWire(m, shape_.fingerprint, &priority_keys_, &priority_errors_);
    std::lock_guard<std::mutex> lock(counters_mutex_);
    if (!st.ok()) {
      if (++rejected_[wire::rejectionReason(st)] <= 5) std::fprintf(stderr, "[poise-replay] rejected priorities: %s\n", st.message().c_str());
      return;
    }
    buffer_->updatePriorities(priority_keys_, priority_errors_);
    ++priority_updates_;
    priority_rows_ += priority_keys_.size();
  };
  while (!stopping_.load()) {
    // Block on new requests only when none is waiting; otherwise poll and keep serving the head.
    const auto wait = pending_.empty() ? std::chrono::milliseconds(100) : std::chrono::milliseconds(0);
    auto n = request_reader_->takeEach<poise_wire_SampleRequest>(wait, 8, handle);
    if (!n.ok()) {
      fail(n.status());
      return;
    }
    auto p = priority_reader_->takeEach<poise_wire_PriorityUpdate>(std::chrono::milliseconds(0), 16, on_priorities);
    if (!p.ok()) {
      fail(p.status());
      return;
    }
    serveHead();
    std::lock_guard<std::mutex> lock(counters_mutex_);
    sample_requests_pending_ = pending_.size();
  }
}

void ReplayServer::onSampleRequest(const poise_wire_SampleRequest& msg) {
  auto req = wire::sampleRequestFromWire(msg, shape_.fingerprint);
  if (!req.ok()) {
    const std::string reason = wire::rejectionReason(req.status());
    uint64_t count;
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      count = ++rejected_[reason];
    }
    if (count <= 5 || count % 1000 == 0)
      std::fprintf(stderr, "[poise-replay] rejected sample request from learner %u (%llu so far for %s): %s\n", msg.learner_id,
                   static_cast<unsigned long long>(count), reason.c_str(), req.status().message().c_str());
    return;
  }
  if (req->cancel) {
    const size_t before = pending_.size();
    std::erase_if(pending_, [&](const PendingRequest& p) {
      return p.info.learner_id == req->learner_id && p.info.request_id <= req->request_id;
    });
    std::lock_guard<std::mutex> lock(counters_mutex_);
    sample_requests_cancelled_ += before - pending_.size();
    return;
  }
  pending_.push_back({*req, Clock::now() + std::chrono::milliseconds(req->timeout_ms)});
  std::lock_guard<std::mutex> lock(counters_mutex_);
  ++sample_requests_;
}

void ReplayServer::serveHead() {
  if (pending_.empty()) return;
  const PendingRequest& head = pending_.front();
  const size_t min_size = std::max<size_t>(head.info.min_size, 1);
  const auto now = Clock::now();
  // Wait in short slices so new requests (and cancels) are read while the head waits.
  const auto slice = std::min<Clock::duration>(std::chrono::milliseconds(5), std::max<Clock::duration>(head.deadline - now, Clock::duration::zero()));
  const Status gate = limiter_->awaitSample(head.info.batch_size, std::chrono::duration_cast<std::chrono::milliseconds>(slice));
  if (gate.code() == StatusCode::kCancelled) return;
  if (gate.ok() && buffer_->sample(static_cast<int>(head.info.batch_size), &sample_scratch_, min_size)) {
    limiter_->sampled(sample_scratch_.size);
    reply(head, Status::Ok());
    pending_.pop_front();
    return;
  }
  if (Clock::now() < head.deadline) return;
  const std::string why = gate.ok() ? "replay holds " + std::to_string(buffer_->size()) + " transitions, fewer than min_size " +
                                          std::to_string(min_size)
                                    : gate.message();
  sample_scratch_.size = 0;
  reply(head, Status(StatusCode::kDeadlineExceeded, why + " (waited " + std::to_string(head.info.timeout_ms) + " ms)"));
  pending_.pop_front();
}

void ReplayServer::reply(const PendingRequest& request, const Status& served) {
  const std::string message = served.message();
  poise_wire_SampleReply msg;
  wire::sampleReplyToWire(sample_scratch_, shape_.dims, request.info.learner_id, request.info.request_id, shape_.fingerprint, served,
                          message, &msg);
  const auto write_started = Clock::now();
  const Status st = reply_writer_->write(&msg);
  const double write_s = std::chrono::duration<double>(Clock::now() - write_started).count();
  std::lock_guard<std::mutex> lock(counters_mutex_);
  // Time inside dds_write for replies: where a slow link's acknowledgements hold the replay back.
  sample_write_s_ += write_s;
  sample_write_max_s_ = std::max(sample_write_max_s_, write_s);
  if (!st.ok()) {
    if (++sample_write_errors_ <= 5) std::fprintf(stderr, "[poise-replay] sample reply: %s\n", st.message().c_str());
  } else if (served.ok()) {
    samples_served_ += static_cast<uint64_t>(sample_scratch_.size);
  } else {
    ++sample_replies_empty_;
  }
}

void ReplayServer::onBatch(const poise_wire_TransitionBatch& msg) {
  auto views = wire::transitionsFromWire(msg, shape_);
  if (!views.ok()) {
    const std::string reason = wire::rejectionReason(views.status());
    uint64_t count;
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      count = ++rejected_[reason];
    }
    if (count <= 5 || count % 1000 == 0)
      std::fprintf(stderr, "[poise-replay] rejected batch from actor %u (%llu so far for %s): %s\n", msg.actor_id,
                   static_cast<unsigned long long>(count), reason.c_str(), views.status().message().c_str());
    return;
  }
  const StreamKey key{msg.actor_id, msg.incarnation};
  const uint64_t seq = msg.sequence_number;
  {
    std::lock_guard<std::mutex> lock(streams_mutex_);
    Stream& st = streams_[key];
    const auto now = Clock::now();
    st.last_seen = now;
    if (seq < st.expected) {  // a re-send of what this replay already holds
      ++st.duplicates;
      return;
    }
    if (seq > st.expected && msg.first_retained > st.expected) {
      // The actor no longer holds the batches in between: lost for good, and said so.
      const uint64_t gone = msg.first_retained - st.expected;
      st.lost += gone;
      std::fprintf(stderr, "[poise-replay] actor %u: batches %llu..%llu are lost (the actor no longer holds them)\n", msg.actor_id,
                   static_cast<unsigned long long>(st.expected), static_cast<unsigned long long>(msg.first_retained - 1));
      st.expected = msg.first_retained;
    }
    if (seq > st.expected) {  // a gap: ask for a re-send from expected (at most once a second)
      ++st.out_of_order;
      if (now - st.last_nack > std::chrono::seconds(1)) {
        ++st.nacks;
        st.last_nack = now;
        streams_changed_ = true;
      }
      return;
    }
    st.expected = seq + 1;
    st.rows_taken += views->size();
    ++st.batches;
  }
  StagedBatch staged{key, seq, wire::TransitionRows(shape_.dims)};
  for (const TransitionView& v : *views) staged.rows.append(v);
  staged_.push_back(std::move(staged));
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    staged_rows_ += views->size();
    inserted_since_start_ += views->size();
  }
  limiter_->notifyChange();  // the flow thread re-evaluates admit (and publishes a nack at once)
}

Status ReplayServer::writeSnapshot() {
  const auto t0 = Clock::now();
  std::map<StreamKey, std::pair<uint64_t, uint64_t>> positions;  // what the snapshot holds: (batches, rows)
  const Status st = buffer_->save(config_.snapshot_path, [&] {
    std::lock_guard<std::mutex> lock(streams_mutex_);
    positions.clear();
    for (const auto& [key, s] : streams_) positions[key] = {s.in_buffer, s.rows_in_buffer};
    return encodeStreams();
  });
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  if (st.ok()) {
    uint64_t rows = 0;
    {
      // On disk now: the actors may forget these batches.
      std::lock_guard<std::mutex> lock(streams_mutex_);
      for (const auto& [key, p] : positions) {
        streams_[key].durable = p.first;
        rows += p.second;
      }
    }
    std::lock_guard<std::mutex> lock(counters_mutex_);
    snapshot_rows_ = rows;
    ++snapshots_written_;
    last_snapshot_ms_ = ms;
    snapshot_error_.clear();
  } else {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++snapshot_failures_;
    snapshot_error_ = st.message();
  }
  return st;
}

void ReplayServer::snapshotLoop() {
  if (config_.snapshot_path.empty() || config_.snapshot_every_s <= 0) return;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config_.snapshot_every_s));
  auto next = Clock::now() + period;
  std::unique_lock<std::mutex> lock(wake_mutex_);
  while (!stopping_.load()) {
    if (wake_.wait_until(lock, next, [this] { return stopping_.load(); })) break;
    lock.unlock();
    const Status st = writeSnapshot();
    if (!st.ok()) std::fprintf(stderr, "[poise-replay] snapshot failed: %s\n", st.message().c_str());
    next = Clock::now() + period;
    lock.lock();
  }
}

void ReplayServer::statsLoop() {
  runEvery(wake_mutex_, wake_, stopping_, config_.stats_every_s, [this] { writeStats(); });
}

std::string ReplayServer::statsJson() const {
  nlohmann::json j;
  j["inserted"] = buffer_->inserted();
  j["size"] = buffer_->size();
  j["capacity"] = buffer_->capacity();
  j["fingerprint"] = fingerprintHex(shape_.fingerprint);
  j["state_layout"] = env_.state;
  j["snapshot_path"] = config_.snapshot_path;
  std::lock_guard<std::mutex> lock(counters_mutex_);
  j["inserted_since_start"] = inserted_since_start_;
  auto perId = [](const std::map<uint32_t, uint64_t>& m) {
    nlohmann::json o = nlohmann::json::object();
    for (const auto& [id, n] : m) o[std::to_string(id)] = n;
    return o;
  };
  {
    std::map<uint32_t, uint64_t> rows, batches, lost;
    uint64_t duplicates = 0, out_of_order = 0, nacks = 0;
    std::lock_guard<std::mutex> streams_lock(streams_mutex_);
    for (const auto& [key, st] : streams_) {
      rows[key.first] += st.rows_taken;
      batches[key.first] += st.batches;
      lost[key.first] += st.lost;
      duplicates += st.duplicates;
      out_of_order += st.out_of_order;
      nacks += st.nacks;
    }
    j["per_actor"] = perId(rows);
    j["restored_per_actor"] = perId(restored_per_actor_);
    j["batches_per_actor"] = perId(batches);
    j["missing_batches"] = perId(lost);
    j["duplicate_batches"] = duplicates;
    j["out_of_order_batches"] = out_of_order;
    j["nacks"] = nacks;
    j["streams"] = streams_.size();
  }
  {
    char inst[24];
    std::snprintf(inst, sizeof inst, "0x%016llx", static_cast<unsigned long long>(replay_instance_));
    j["replay_instance"] = inst;
  }
  j["snapshot_kept_aside"] = snapshot_kept_aside_;
  j["rejected"] = nlohmann::json::object();
  for (const auto& [reason, n] : rejected_) j["rejected"][reason] = n;
  j["sample_requests"] = sample_requests_;
  j["samples_served"] = samples_served_;
  j["sample_replies_empty"] = sample_replies_empty_;
  j["sample_write_errors"] = sample_write_errors_;
  j["sample_write_s"] = sample_write_s_;
  j["sample_write_max_s"] = sample_write_max_s_;
  j["sample_requests_cancelled"] = sample_requests_cancelled_;
  j["sample_requests_pending"] = sample_requests_pending_;
  j["staged_rows"] = staged_rows_;
  j["priority_updates"] = priority_updates_;
  j["priority_rows"] = priority_rows_;
  j["flow_messages"] = flow_messages_;
  {
    const RateLimiterStats r = limiter_->stats();
    const RateLimiterConfig& rc = limiter_->config();
    const double after_warmup = static_cast<double>(r.inserted) - static_cast<double>(rc.min_size);
    j["rate_limiter"] = {{"samples_per_insert", rc.samples_per_insert}, {"tolerance_inserts", rc.tolerance_inserts},
                         {"min_size", rc.min_size}, {"inserted", r.inserted}, {"sampled", r.sampled},
                         {"observed_samples_per_insert", after_warmup > 0 ? static_cast<double>(r.sampled) / after_warmup : 0.0},
                         {"insert_waits", r.insert_waits}, {"insert_wait_s", r.insert_wait_s},
                         {"sample_waits", r.sample_waits}, {"sample_wait_s", r.sample_wait_s}};
  }
  j["snapshots_written"] = snapshots_written_;
  j["snapshot_failures"] = snapshot_failures_;
  j["snapshot_error"] = snapshot_error_;
  j["snapshot_rows"] = snapshot_rows_;
  j["last_snapshot_ms"] = last_snapshot_ms_;
  j["snapshot_max_lock_ms"] = buffer_->lastSaveMaxLockMs();  // longest inserts/samples waited for it
  j["restored_rows"] = restored_rows_;
  j["restored_sampled"] = restored_sampled_;
  j["restore_error"] = restore_error_;
  j["error"] = error_;
  j["uptime_s"] = std::chrono::duration<double>(Clock::now() - started_at_).count();
  return j.dump();
}

namespace {
constexpr char kSampledTag[8] = {'P', 'O', 'I', 'S', 'E', 'S', 'M', 'P'};
}  // namespace

std::string ReplayServer::sampledCountPath() const { return config_.snapshot_path + ".sampled"; }

uint64_t ReplayServer::readSampledCount() const {
  if (config_.snapshot_path.empty() || !std::filesystem::exists(sampledCountPath())) return 0;
  auto bytes = readWholeFile(sampledCountPath());
  auto payload = bytes.ok() ? openSealed(*bytes, kSampledTag, sampledCountPath()) : Result<std::string>(bytes.status());
  char* end = nullptr;
  const unsigned long long v = payload.ok() ? std::strtoull(payload->c_str(), &end, 10) : 0;
  if (!payload.ok() || end == payload->c_str() || *end != '\n') {
    // A damaged count costs only its correction: the snapshot's own count is used.
    std::fprintf(stderr, "[poise-replay] %s: not used (%s)\n", sampledCountPath().c_str(),
                 payload.ok() ? "not a count" : payload.status().message().c_str());
    return 0;
  }
  return v;
}

void ReplayServer::writeSampledCount() {
  if (config_.snapshot_path.empty()) return;
  const uint64_t sampled = limiter_->stats().sampled;
  if (sampled == last_sampled_written_) return;
  const Status st = writeFileAtomically(sampledCountPath(), sealWithChecksum(std::to_string(sampled) + "\n", kSampledTag));
  if (st.ok()) last_sampled_written_ = sampled;
  else std::fprintf(stderr, "[poise-replay] %s: %s\n", sampledCountPath().c_str(), st.message().c_str());
}

void ReplayServer::writeStats() {
  writeSampledCount();
  const std::string json = statsJson();
  if (!config_.stats_path.empty()) {
    const Status st = writeFileAtomically(config_.stats_path, json + "\n");
    if (!st.ok()) std::fprintf(stderr, "[poise-replay] stats: %s\n", st.message().c_str());
  }
  if (heartbeat_writer_) {
    uint64_t sequence_number;
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      sequence_number = heartbeat_seq_++;
    }
    const Status st = publishHeartbeat(*heartbeat_writer_, "replay", 0, shape_.fingerprint, sequence_number, json);
    if (!st.ok()) std::fprintf(stderr, "[poise-replay] heartbeat: %s\n", st.message().c_str());
  }
}

}  // namespace poise
