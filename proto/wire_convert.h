// Wire conversion: the one place that converts between the DDS wire types of proto/poise_wire.idl
// and Poise's in-process types, and validates every incoming message.
//
// Contract:
// - wireFingerprint() is what every message carries: FNV-1a of the robot fingerprint
//   (RobotModel::fingerprint), the state layout name and the state and action sizes. Producers and
//   consumers (actors, replay, learner, IK server) compute it the same way from their own config.
// - *ToWire() fill a wire struct whose sequences POINT INTO the caller's memory (no copy, _release
//   false): the source must outlive the write of that struct.
// - *FromWire() validate first (format_version, fingerprint, dims, every array length, finite
//   values) and return a Status naming the field, e.g.
//   "TransitionBatch.states: expected 64*104 floats, got 10". A foreign or malformed message is an
//   expected outcome: never an abort. rejectionReason(status) is the field name before the first
//   ": " ("TransitionBatch.states"), the key under which a receiver counts its rejections.
// - transitionsFromWire() returns views into the wire sample (valid while the sample, e.g. a DDS
//   loan, is); each is ready for ReplayBuffer::insert.
// - No state, thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "common/transition.h"
#include "poise_wire.h"

namespace poise::wire {

inline constexpr uint32_t kFormatVersion = poise_wire_kWireFormatVersion;
inline constexpr uint32_t kMaxBatchRows = 1u << 16;  // larger TransitionBatch counts are rejected

uint64_t wireFingerprint(uint64_t robot_fingerprint, const std::string& state_layout, int state_size, int action_size);

// What a receiver expects of incoming transitions.
struct TransitionShape {
  uint64_t fingerprint = 0;
  ReplayDims dims;  // goal is the achieved_goal width (3 for the hand position)
};

// Owning, growable rows of transitions (the actor's batch under construction), row-major.
struct TransitionRows {
  ReplayDims dims;
  int count = 0;
  std::vector<float> state, action, reward, next_state, achieved_goal;
  std::vector<uint8_t> terminal, safe;
  std::vector<uint64_t> episode, policy_version;
  std::vector<uint32_t> step;

  explicit TransitionRows(ReplayDims d = {}) : dims(d) {}
  void clear();
  // Copies one transition in; its pointers must cover dims (achieved_goal may be null iff goal == 0).
  void append(const TransitionView& t);
  // Row i as a view into these vectors (actor_id from the argument).
  TransitionView view(int i, uint32_t actor_id) const;
};

// ---- TransitionBatch ----
// Where a batch sits in its actor's stream (proto/poise_wire.idl, TransitionBatch).
struct StreamPosition {
  uint32_t actor_id = 0;
  uint64_t incarnation = 0;
  uint64_t sequence_number = 0;
  uint64_t first_retained = 0;
};
void transitionsToWire(const TransitionRows& rows, const StreamPosition& position, uint64_t fingerprint,
                       poise_wire_TransitionBatch* out);
Status validateTransitions(const poise_wire_TransitionBatch& msg, const TransitionShape& expected);
Result<std::vector<TransitionView>> transitionsFromWire(const poise_wire_TransitionBatch& msg, const TransitionShape& expected);

// ---- PolicyWeights ----
// The envelope only: its payload is an encoded policy file (actor/policy.h), which this layer does
// not read. actor/policy_wire.h builds and decodes whole messages on top of these two.
struct WeightsEnvelope {
  uint64_t version = 0;           // the policy's version
  uint64_t learner_updates = 0;
  const uint8_t* payload = nullptr;  // encodePolicy() bytes (into the message or the caller's memory)
  size_t payload_size = 0;
};
// Points into `payload` (it must outlive the write).
void weightsEnvelopeToWire(const WeightsEnvelope& envelope, uint64_t fingerprint, poise_wire_PolicyWeights* out);
// Checks format_version, fingerprint and a non-empty payload; the payload points into `msg`.
Result<WeightsEnvelope> weightsEnvelopeFromWire(const poise_wire_PolicyWeights& msg, uint64_t expected_fingerprint);

// ---- SampleRequest / SampleReply ----
struct SampleRequestInfo {
  uint32_t learner_id = 0;
  uint64_t request_id = 0;
  uint32_t batch_size = 0;
  uint32_t min_size = 1;
  uint32_t timeout_ms = 0;
  bool cancel = false;  // batch_size 0 on the wire: drop this learner's pending requests with id <= request_id
};
inline constexpr uint32_t kMaxSampleRows = 1u << 16;  // larger batch_size / count values are rejected
void sampleRequestToWire(const SampleRequestInfo& info, uint64_t fingerprint, poise_wire_SampleRequest* out);
// Checks format_version, fingerprint and batch_size in 0..kMaxSampleRows (0 = cancel).
Result<SampleRequestInfo> sampleRequestFromWire(const poise_wire_SampleRequest& msg, uint64_t expected_fingerprint);

// A decoded reply: `served` is the replay's answer (ok, or the status it sent with count 0);
// `batch` is an owning copy (empty unless served is ok).
struct SampleReplyInfo {
  uint32_t learner_id = 0;
  uint64_t request_id = 0;
  Status served;
  SampleBatch batch;
};
// Points into `batch` and `status_message` (they must outlive the write). A non-ok `served` sends
// count 0 and empty arrays whatever `batch` holds; `status_message` holds served's message.
void sampleReplyToWire(const SampleBatch& batch, const ReplayDims& dims, uint32_t learner_id, uint64_t request_id,
                       uint64_t fingerprint, const Status& served, const std::string& status_message,
                       poise_wire_SampleReply* out);
// Checks format_version, fingerprint, dims, every array length and finite values; copies the rows.
Result<SampleReplyInfo> sampleReplyFromWire(const poise_wire_SampleReply& msg, uint64_t expected_fingerprint,
                                            const ReplayDims& expected);

// ---- Heartbeat ----
struct HeartbeatInfo {
  std::string role;
  uint32_t id = 0;
  uint64_t fingerprint = 0;
  uint64_t sequence_number = 0;
  int64_t unix_time_ms = 0;
  std::string stats_json;
};
// Points into `info` (its strings must outlive the write).
void heartbeatToWire(const HeartbeatInfo& info, poise_wire_Heartbeat* out);
Result<HeartbeatInfo> heartbeatFromWire(const poise_wire_Heartbeat& msg);

// ---- PriorityUpdate ---- (points into keys / td_errors: they must outlive the write)
void prioritiesToWire(const std::vector<uint64_t>& keys, const std::vector<float>& td_errors, uint32_t learner_id, uint64_t fingerprint,
                      poise_wire_PriorityUpdate* out);
// Checks format_version, fingerprint, equal lengths (at most kMaxSampleRows) and finite errors.
Status prioritiesFromWire(const poise_wire_PriorityUpdate& msg, uint64_t expected_fingerprint, std::vector<uint64_t>* keys,
                          std::vector<float>* td_errors);

// The replay's flow control (rate limiter state) and acknowledgements for the actors.
struct FlowInfo {
  uint64_t sequence_number = 0;
  bool admit = true;
  uint64_t inserted = 0;
  uint64_t replay_instance = 0;
  // One entry per stream, equal lengths (the wire's stream_* columns).
  std::vector<uint32_t> stream_actor_ids, stream_nacks;
  std::vector<uint64_t> stream_incarnations, stream_expected, stream_durable;

  void addStream(uint32_t actor_id, uint64_t incarnation, uint64_t expected, uint64_t durable, uint32_t nacks);
  // The index of the stream (actor_id, incarnation), or -1.
  int findStream(uint32_t actor_id, uint64_t incarnation) const;
};
inline constexpr uint32_t kMaxFlowStreams = 4096;
// Points into `info`'s vectors (see *ToWire above).
void flowToWire(const FlowInfo& info, uint64_t fingerprint, poise_wire_FlowControl* out);
// Checks format_version, fingerprint, admit and the stream columns (equal lengths, at most
// kMaxFlowStreams, expected >= durable).
Result<FlowInfo> flowFromWire(const poise_wire_FlowControl& msg, uint64_t expected_fingerprint);

// "TransitionBatch.states" for "TransitionBatch.states: expected ..."; "unknown" when there is none.
std::string rejectionReason(const Status& status);

}  // namespace poise::wire
