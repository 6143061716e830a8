#include "proto/wire_convert.h"

#include <chrono>
#include <cmath>
#include <cstdio>

#include "common/atomic_file.h"

namespace poise::wire {
namespace {

std::string hex(uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(v));
  return buf;
}

template <typename T, typename Seq>
void copyFrom(const Seq& seq, std::vector<T>* v) {
  v->assign(seq._buffer, seq._buffer + seq._length);
}

template <typename T, typename Seq>
void pointTo(const std::vector<T>& v, Seq* seq) {
  seq->_buffer = const_cast<T*>(v.data());
  seq->_length = static_cast<uint32_t>(v.size());
  seq->_maximum = static_cast<uint32_t>(v.size());
  seq->_release = false;
}

template <typename Seq>
Status checkLength(const char* field, const Seq& seq, uint32_t count, uint32_t width, const char* unit,
                   const char* type = "TransitionBatch") {
  const uint64_t expected = uint64_t{count} * width;
  if (seq._length != expected || (expected > 0 && seq._buffer == nullptr)) {
    std::string exp = width == 1 ? std::to_string(count) : std::to_string(count) + "*" + std::to_string(width);
    return invalidArgument(std::string(type) + "." + field + ": expected " + exp + " " + unit + ", got " +
                           std::to_string(seq._length));
  }
  return Status::Ok();
}

Status checkFinite(const char* field, const dds_sequence_float& seq, const char* type = "TransitionBatch") {
  for (uint32_t i = 0; i < seq._length; ++i)
    if (!std::isfinite(seq._buffer[i]))
      return invalidArgument(std::string(type) + "." + field + ": non-finite value at index " + std::to_string(i));
  return Status::Ok();
}

}  // namespace

uint64_t wireFingerprint(uint64_t robot_fingerprint, const std::string& state_layout, int state_size, int action_size) {
  uint64_t h = fnv1a64(&robot_fingerprint, sizeof robot_fingerprint);
  h = fnv1a64(state_layout.data(), state_layout.size(), h);
  const int32_t sizes[2] = {state_size, action_size};
  return fnv1a64(sizes, sizeof sizes, h);
}


// ---- TransitionRows ----

void TransitionRows::clear() {
  count = 0;
  state.clear(), action.clear(), reward.clear(), next_state.clear(), achieved_goal.clear();
  terminal.clear(), safe.clear(), episode.clear(), policy_version.clear(), step.clear();
}

void TransitionRows::append(const TransitionView& t) {
  POISE_DEMAND(t.state != nullptr && t.action != nullptr && t.next_state != nullptr);
  POISE_DEMAND(dims.goal == 0 || t.achieved_goal != nullptr);
  state.insert(state.end(), t.state, t.state + dims.state);
  action.insert(action.end(), t.action, t.action + dims.action);
  reward.push_back(t.reward);
  next_state.insert(next_state.end(), t.next_state, t.next_state + dims.state);
  if (dims.goal > 0) achieved_goal.insert(achieved_goal.end(), t.achieved_goal, t.achieved_goal + dims.goal);
  terminal.push_back(t.terminal ? 1 : 0);
  safe.push_back(t.safe ? 1 : 0);
  episode.push_back(t.episode);
  step.push_back(t.step);
  policy_version.push_back(t.policy_version);
  ++count;
}

TransitionView TransitionRows::view(int i, uint32_t actor_id) const {
  POISE_DEMAND(i >= 0 && i < count);
  TransitionView v;
  v.state = state.data() + size_t(i) * dims.state;
  v.action = action.data() + size_t(i) * dims.action;
  v.reward = reward[i];
  v.next_state = next_state.data() + size_t(i) * dims.state;
  v.terminal = terminal[i] != 0;
  v.achieved_goal = dims.goal > 0 ? achieved_goal.data() + size_t(i) * dims.goal : nullptr;
  v.safe = safe[i] != 0;
  v.actor_id = actor_id;
  v.episode = episode[i];
  v.step = step[i];
  v.policy_version = policy_version[i];
  return v;
}

// ---- TransitionBatch ----

void transitionsToWire(const TransitionRows& rows, const StreamPosition& position, uint64_t fingerprint,
                       poise_wire_TransitionBatch* out) {
  *out = poise_wire_TransitionBatch{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->actor_id = position.actor_id;
  out->incarnation = position.incarnation;
  out->sequence_number = position.sequence_number;
  out->first_retained = position.first_retained;
  out->count = static_cast<uint32_t>(rows.count);
  out->state_dim = static_cast<uint32_t>(rows.dims.state);
  out->action_dim = static_cast<uint32_t>(rows.dims.action);
  out->goal_dim = static_cast<uint32_t>(rows.dims.goal);
  pointTo(rows.state, &out->states);
  pointTo(rows.action, &out->actions);
  pointTo(rows.reward, &out->rewards);
  pointTo(rows.next_state, &out->next_states);
  pointTo(rows.achieved_goal, &out->achieved_goals);
  pointTo(rows.terminal, &out->terminals);
  pointTo(rows.safe, &out->safe);
  pointTo(rows.episode, &out->episodes);
  pointTo(rows.step, &out->steps);
  pointTo(rows.policy_version, &out->policy_versions);
}

Status validateTransitions(const poise_wire_TransitionBatch& m, const TransitionShape& e) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("TransitionBatch.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != e.fingerprint)
    return invalidArgument("TransitionBatch.fingerprint: expected " + hex(e.fingerprint) + ", got " + hex(m.fingerprint) +
                           " (another robot, state layout or action size)");
  auto dim = [](const char* f, uint32_t got, int want) -> Status {
    if (got != static_cast<uint32_t>(want))
      return invalidArgument(std::string("TransitionBatch.") + f + ": expected " + std::to_string(want) + ", got " + std::to_string(got));
    return Status::Ok();
  };
  POISE_RETURN_IF_ERROR(dim("state_dim", m.state_dim, e.dims.state));
  POISE_RETURN_IF_ERROR(dim("action_dim", m.action_dim, e.dims.action));
  POISE_RETURN_IF_ERROR(dim("goal_dim", m.goal_dim, e.dims.goal));
  if (m.first_retained > m.sequence_number)
    return invalidArgument("TransitionBatch.first_retained: " + std::to_string(m.first_retained) + " is after sequence_number " +
                           std::to_string(m.sequence_number));
  if (m.count == 0 || m.count > kMaxBatchRows)
    return invalidArgument("TransitionBatch.count: expected 1.." + std::to_string(kMaxBatchRows) + ", got " + std::to_string(m.count));
  const uint32_t n = m.count;
  POISE_RETURN_IF_ERROR(checkLength("states", m.states, n, m.state_dim, "floats"));
  POISE_RETURN_IF_ERROR(checkLength("actions", m.actions, n, m.action_dim, "floats"));
  POISE_RETURN_IF_ERROR(checkLength("rewards", m.rewards, n, 1, "floats"));
  POISE_RETURN_IF_ERROR(checkLength("next_states", m.next_states, n, m.state_dim, "floats"));
  POISE_RETURN_IF_ERROR(checkLength("achieved_goals", m.achieved_goals, n, m.goal_dim, "floats"));
  POISE_RETURN_IF_ERROR(checkLength("terminals", m.terminals, n, 1, "flags"));
  POISE_RETURN_IF_ERROR(checkLength("safe", m.safe, n, 1, "flags"));
  POISE_RETURN_IF_ERROR(checkLength("episodes", m.episodes, n, 1, "ids"));
  POISE_RETURN_IF_ERROR(checkLength("steps", m.steps, n, 1, "ids"));
  POISE_RETURN_IF_ERROR(checkLength("policy_versions", m.policy_versions, n, 1, "ids"));
  POISE_RETURN_IF_ERROR(checkFinite("states", m.states));
  POISE_RETURN_IF_ERROR(checkFinite("actions", m.actions));
  POISE_RETURN_IF_ERROR(checkFinite("rewards", m.rewards));
  POISE_RETURN_IF_ERROR(checkFinite("next_states", m.next_states));
  POISE_RETURN_IF_ERROR(checkFinite("achieved_goals", m.achieved_goals));
  return Status::Ok();
}

Result<std::vector<TransitionView>> transitionsFromWire(const poise_wire_TransitionBatch& m, const TransitionShape& e) {
  POISE_RETURN_IF_ERROR(validateTransitions(m, e));
  std::vector<TransitionView> views(m.count);
  for (uint32_t i = 0; i < m.count; ++i) {
    TransitionView& v = views[i];
    v.state = m.states._buffer + size_t(i) * m.state_dim;
    v.action = m.actions._buffer + size_t(i) * m.action_dim;
    v.reward = m.rewards._buffer[i];
    v.next_state = m.next_states._buffer + size_t(i) * m.state_dim;
    v.terminal = m.terminals._buffer[i] != 0;
    v.achieved_goal = m.goal_dim > 0 ? m.achieved_goals._buffer + size_t(i) * m.goal_dim : nullptr;
    v.safe = m.safe._buffer[i] != 0;
    v.actor_id = m.actor_id;
    v.episode = m.episodes._buffer[i];
    v.step = m.steps._buffer[i];
    v.policy_version = m.policy_versions._buffer[i];
  }
  return views;
}

// ---- PolicyWeights ----

void weightsEnvelopeToWire(const WeightsEnvelope& envelope, uint64_t fingerprint, poise_wire_PolicyWeights* out) {
  *out = poise_wire_PolicyWeights{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->version = envelope.version;
  out->learner_updates = envelope.learner_updates;
  out->policy._maximum = out->policy._length = static_cast<uint32_t>(envelope.payload_size);
  out->policy._buffer = const_cast<uint8_t*>(envelope.payload);
  out->policy._release = false;
}

Result<WeightsEnvelope> weightsEnvelopeFromWire(const poise_wire_PolicyWeights& m, uint64_t expected_fingerprint) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("PolicyWeights.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != expected_fingerprint)
    return invalidArgument("PolicyWeights.fingerprint: expected " + hex(expected_fingerprint) + ", got " + hex(m.fingerprint) +
                           " (another robot, state layout or action size)");
  if (m.policy._length == 0 || m.policy._buffer == nullptr) return invalidArgument("PolicyWeights.policy: empty");
  WeightsEnvelope e;
  e.version = m.version;
  e.learner_updates = m.learner_updates;
  e.payload = m.policy._buffer;
  e.payload_size = m.policy._length;
  return e;
}

// ---- SampleRequest / SampleReply ----

void sampleRequestToWire(const SampleRequestInfo& info, uint64_t fingerprint, poise_wire_SampleRequest* out) {
  *out = poise_wire_SampleRequest{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->learner_id = info.learner_id;
  out->request_id = info.request_id;
  out->batch_size = info.cancel ? 0 : info.batch_size;
  out->min_size = info.min_size;
  out->timeout_ms = info.timeout_ms;
}

Result<SampleRequestInfo> sampleRequestFromWire(const poise_wire_SampleRequest& m, uint64_t expected_fingerprint) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("SampleRequest.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != expected_fingerprint)
    return invalidArgument("SampleRequest.fingerprint: expected " + hex(expected_fingerprint) + ", got " + hex(m.fingerprint) +
                           " (another robot, state layout or action size)");
  if (m.batch_size > kMaxSampleRows)
    return invalidArgument("SampleRequest.batch_size: expected 0 (cancel) or 1.." + std::to_string(kMaxSampleRows) + ", got " +
                           std::to_string(m.batch_size));
  SampleRequestInfo info;
  info.learner_id = m.learner_id;
  info.request_id = m.request_id;
  info.batch_size = m.batch_size;
  info.min_size = m.min_size;
  info.timeout_ms = m.timeout_ms;
  info.cancel = m.batch_size == 0;
  return info;
}

void sampleReplyToWire(const SampleBatch& b, const ReplayDims& dims, uint32_t learner_id, uint64_t request_id,
                       uint64_t fingerprint, const Status& served, const std::string& status_message,
                       poise_wire_SampleReply* out) {
  *out = poise_wire_SampleReply{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->learner_id = learner_id;
  out->request_id = request_id;
  out->status_code = static_cast<uint32_t>(served.code());
  out->status_message = const_cast<char*>(status_message.c_str());
  out->state_dim = static_cast<uint32_t>(dims.state);
  out->action_dim = static_cast<uint32_t>(dims.action);
  out->goal_dim = static_cast<uint32_t>(dims.goal);
  if (!served.ok()) return;  // count 0, empty sequences
  out->count = static_cast<uint32_t>(b.size);
  pointTo(b.state, &out->states);
  pointTo(b.action, &out->actions);
  pointTo(b.reward, &out->rewards);
  pointTo(b.next_state, &out->next_states);
  pointTo(b.terminal, &out->terminals);
  pointTo(b.weight, &out->weights);
  pointTo(b.hindsight_goal, &out->hindsight_goals);
  pointTo(b.key, &out->keys);
  pointTo(b.policy_version, &out->policy_versions);
  pointTo(b.relabeled, &out->relabeled);
  pointTo(b.safe, &out->safe);
}

Result<SampleReplyInfo> sampleReplyFromWire(const poise_wire_SampleReply& m, uint64_t expected_fingerprint,
                                            const ReplayDims& e) {
  constexpr const char* kType = "SampleReply";
  if (m.format_version != kFormatVersion)
    return invalidArgument("SampleReply.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != expected_fingerprint)
    return invalidArgument("SampleReply.fingerprint: expected " + hex(expected_fingerprint) + ", got " + hex(m.fingerprint) +
                           " (another robot, state layout or action size)");
  SampleReplyInfo info;
  info.learner_id = m.learner_id;
  info.request_id = m.request_id;
  if (m.status_code != 0) {
    if (m.status_code > static_cast<uint32_t>(StatusCode::kUnavailable))
      return invalidArgument("SampleReply.status_code: unknown value " + std::to_string(m.status_code));
    if (m.count != 0) return invalidArgument("SampleReply.count: expected 0 with status_code " + std::to_string(m.status_code) +
                                             ", got " + std::to_string(m.count));
    info.served = Status(static_cast<StatusCode>(m.status_code), m.status_message ? m.status_message : "");
    return info;
  }
  auto dim = [](const char* f, uint32_t got, int want) -> Status {
    if (got != static_cast<uint32_t>(want))
      return invalidArgument(std::string("SampleReply.") + f + ": expected " + std::to_string(want) + ", got " + std::to_string(got));
    return Status::Ok();
  };
  POISE_RETURN_IF_ERROR(dim("state_dim", m.state_dim, e.state));
  POISE_RETURN_IF_ERROR(dim("action_dim", m.action_dim, e.action));
  POISE_RETURN_IF_ERROR(dim("goal_dim", m.goal_dim, e.goal));
  if (m.count == 0 || m.count > kMaxSampleRows)
    return invalidArgument("SampleReply.count: expected 1.." + std::to_string(kMaxSampleRows) + ", got " + std::to_string(m.count));
  const uint32_t n = m.count;
  POISE_RETURN_IF_ERROR(checkLength("states", m.states, n, m.state_dim, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("actions", m.actions, n, m.action_dim, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("rewards", m.rewards, n, 1, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("next_states", m.next_states, n, m.state_dim, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("terminals", m.terminals, n, 1, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("weights", m.weights, n, 1, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("hindsight_goals", m.hindsight_goals, n, m.goal_dim, "floats", kType));
  POISE_RETURN_IF_ERROR(checkLength("keys", m.keys, n, 1, "ids", kType));
  POISE_RETURN_IF_ERROR(checkLength("policy_versions", m.policy_versions, n, 1, "ids", kType));
  POISE_RETURN_IF_ERROR(checkLength("relabeled", m.relabeled, n, 1, "flags", kType));
  POISE_RETURN_IF_ERROR(checkLength("safe", m.safe, n, 1, "flags", kType));
  POISE_RETURN_IF_ERROR(checkFinite("states", m.states, kType));
  POISE_RETURN_IF_ERROR(checkFinite("actions", m.actions, kType));
  POISE_RETURN_IF_ERROR(checkFinite("rewards", m.rewards, kType));
  POISE_RETURN_IF_ERROR(checkFinite("next_states", m.next_states, kType));
  POISE_RETURN_IF_ERROR(checkFinite("terminals", m.terminals, kType));
  POISE_RETURN_IF_ERROR(checkFinite("weights", m.weights, kType));
  POISE_RETURN_IF_ERROR(checkFinite("hindsight_goals", m.hindsight_goals, kType));
  SampleBatch& b = info.batch;
  b.size = static_cast<int>(n);
  copyFrom(m.states, &b.state);
  copyFrom(m.actions, &b.action);
  copyFrom(m.rewards, &b.reward);
  copyFrom(m.next_states, &b.next_state);
  copyFrom(m.terminals, &b.terminal);
  copyFrom(m.weights, &b.weight);
  copyFrom(m.hindsight_goals, &b.hindsight_goal);
  copyFrom(m.keys, &b.key);
  copyFrom(m.policy_versions, &b.policy_version);
  copyFrom(m.relabeled, &b.relabeled);
  copyFrom(m.safe, &b.safe);
  return info;
}

// ---- Heartbeat ----

void heartbeatToWire(const HeartbeatInfo& info, poise_wire_Heartbeat* out) {
  *out = poise_wire_Heartbeat{};
  out->role = const_cast<char*>(info.role.c_str());
  out->id = info.id;
  out->format_version = kFormatVersion;
  out->fingerprint = info.fingerprint;
  out->sequence_number = info.sequence_number;
  out->unix_time_ms = info.unix_time_ms;
  out->stats_json = const_cast<char*>(info.stats_json.c_str());
}

Result<HeartbeatInfo> heartbeatFromWire(const poise_wire_Heartbeat& m) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("Heartbeat.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  HeartbeatInfo h;
  h.role = m.role ? m.role : "";
  h.id = m.id;
  h.fingerprint = m.fingerprint;
  h.sequence_number = m.sequence_number;
  h.unix_time_ms = m.unix_time_ms;
  h.stats_json = m.stats_json ? m.stats_json : "";
  return h;
}

void prioritiesToWire(const std::vector<uint64_t>& keys, const std::vector<float>& td_errors, uint32_t learner_id, uint64_t fingerprint,
                      poise_wire_PriorityUpdate* out) {
  *out = poise_wire_PriorityUpdate{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->learner_id = learner_id;
  pointTo(keys, &out->keys);
  pointTo(td_errors, &out->td_errors);
}

Status prioritiesFromWire(const poise_wire_PriorityUpdate& m, uint64_t expected_fingerprint, std::vector<uint64_t>* keys,
                          std::vector<float>* td_errors) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("PriorityUpdate.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != expected_fingerprint)
    return invalidArgument("PriorityUpdate.fingerprint: expected " + hex(expected_fingerprint) + ", got " + hex(m.fingerprint));
  if (m.keys._length > kMaxSampleRows)
    return invalidArgument("PriorityUpdate.keys: at most " + std::to_string(kMaxSampleRows) + ", got " + std::to_string(m.keys._length));
  POISE_RETURN_IF_ERROR(checkLength("td_errors", m.td_errors, m.keys._length, 1, "values", "PriorityUpdate"));
  if (m.keys._length > 0 && m.keys._buffer == nullptr) return invalidArgument("PriorityUpdate.keys: missing");
  POISE_RETURN_IF_ERROR(checkFinite("td_errors", m.td_errors, "PriorityUpdate"));
  copyFrom(m.keys, keys);
  copyFrom(m.td_errors, td_errors);
  return Status::Ok();
}

void flowToWire(const FlowInfo& info, uint64_t fingerprint, poise_wire_FlowControl* out) {
  *out = poise_wire_FlowControl{};
  out->format_version = kFormatVersion;
  out->fingerprint = fingerprint;
  out->sequence_number = info.sequence_number;
  out->admit = info.admit ? 1 : 0;
  out->inserted = info.inserted;
  out->replay_instance = info.replay_instance;
  pointTo(info.stream_actor_ids, &out->stream_actor_ids);
  pointTo(info.stream_incarnations, &out->stream_incarnations);
  pointTo(info.stream_expected, &out->stream_expected);
  pointTo(info.stream_durable, &out->stream_durable);
  pointTo(info.stream_nacks, &out->stream_nacks);
}

void FlowInfo::addStream(uint32_t actor_id, uint64_t incarnation, uint64_t expected, uint64_t durable, uint32_t nacks) {
  stream_actor_ids.push_back(actor_id);
  stream_incarnations.push_back(incarnation);
  stream_expected.push_back(expected);
  stream_durable.push_back(durable);
  stream_nacks.push_back(nacks);
}

int FlowInfo::findStream(uint32_t actor_id, uint64_t incarnation) const {
  for (size_t i = 0; i < stream_actor_ids.size(); ++i)
    if (stream_actor_ids[i] == actor_id && stream_incarnations[i] == incarnation) return static_cast<int>(i);
  return -1;
}

Result<FlowInfo> flowFromWire(const poise_wire_FlowControl& m, uint64_t expected_fingerprint) {
  if (m.format_version != kFormatVersion)
    return invalidArgument("FlowControl.format_version: expected " + std::to_string(kFormatVersion) + ", got " +
                           std::to_string(m.format_version));
  if (m.fingerprint != expected_fingerprint)
    return invalidArgument("FlowControl.fingerprint: expected " + hex(expected_fingerprint) + ", got " + hex(m.fingerprint));
  if (m.admit > 1) return invalidArgument("FlowControl.admit: expected 0 or 1, got " + std::to_string(m.admit));
  const uint32_t n = m.stream_actor_ids._length;
  if (n > kMaxFlowStreams)
    return invalidArgument("FlowControl.stream_actor_ids: at most " + std::to_string(kMaxFlowStreams) + " streams, got " + std::to_string(n));
  POISE_RETURN_IF_ERROR(checkLength("stream_incarnations", m.stream_incarnations, n, 1, "ids", "FlowControl"));
  POISE_RETURN_IF_ERROR(checkLength("stream_expected", m.stream_expected, n, 1, "ids", "FlowControl"));
  POISE_RETURN_IF_ERROR(checkLength("stream_durable", m.stream_durable, n, 1, "ids", "FlowControl"));
  POISE_RETURN_IF_ERROR(checkLength("stream_nacks", m.stream_nacks, n, 1, "ids", "FlowControl"));
  FlowInfo f;
  f.sequence_number = m.sequence_number;
  f.admit = m.admit == 1;
  f.inserted = m.inserted;
  f.replay_instance = m.replay_instance;
  for (uint32_t i = 0; i < n; ++i) {
    if (m.stream_durable._buffer[i] > m.stream_expected._buffer[i])
      return invalidArgument("FlowControl.stream_durable[" + std::to_string(i) + "]: after stream_expected");
    f.addStream(m.stream_actor_ids._buffer[i], m.stream_incarnations._buffer[i], m.stream_expected._buffer[i], m.stream_durable._buffer[i],
                m.stream_nacks._buffer[i]);
  }
  return f;
}

std::string rejectionReason(const Status& status) {
  const std::string& m = status.message();
  const size_t colon = m.find(": ");
  return colon == std::string::npos || colon == 0 ? std::string("unknown") : m.substr(0, colon);
}

}  // namespace poise::wire
