// DDS transport: RAII C++ wrappers over the Cyclone DDS C API (participant, writer, reader) and the
// QoS of every Poise topic (DESIGN.md section 2). The wire types are the idlc-generated C structs
// of proto/poise_wire.idl; proto/wire_convert.h converts them to and from in-process types.
//
// Contract:
// - Participant::create(domain, network): one participant on that domain id. When CYCLONEDDS_URI
//   is unset or empty it first creates the domain with the configuration generated from
//   `network` (proto/dds_network.h; loopback by default); otherwise Cyclone reads CYCLONEDDS_URI.
//   Use one Participant per domain per process. Writers and readers must not outlive their Participant.
// - QoS per topic (TopicQos):
//     kTransitions    reliable, keep-all, resource limits kTransitionQueueDepth samples on both
//                     sides: a slow reader pushes back; write() blocks up to max_blocking_time
//                     (kTransitionsMaxBlocking) and then returns kDeadlineExceeded (never drops).
//     kPolicyWeights  reliable, transient-local, keep-last 1 (late joiners get the latest); also
//                     the replay's FlowControl state.
//     kStats          best-effort, volatile, keep-last 1 (per instance: per role and id).
//     kRequestReply   reliable, volatile, keep-all with resource limits (sample request/reply).
// - Every blocking call takes a timeout: write() (the QoS max_blocking_time), Reader::takeEach(),
//   Writer::waitForReaders(), Writer::waitForAcks(). Reader::cancel() wakes a takeEach() in
//   progress from any thread and makes later calls return at once (no data taken).
// - Thread safety: the Cyclone C API is thread-safe; a Writer may be used from several threads; a
//   Reader's takeEach() from one thread at a time, cancel() from any.
// - Errors are Status values naming the topic and the DDS return code.
#pragma once

#include <dds/dds.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "poise_wire.h"
#include "proto/dds_network.h"

namespace poise::dds {

enum class TopicQos { kTransitions, kPolicyWeights, kStats, kRequestReply };

inline constexpr int kTransitionQueueDepth = 16;  // TransitionBatch messages held per side (small: rows waiting in DDS age, and the rate limiter's backpressure should reach the actors soon)
inline constexpr std::chrono::milliseconds kTransitionsMaxBlocking{1000};

// The topic of each wire type: its name, generated descriptor and QoS.
template <typename Wire>
struct TopicOf;
template <>
struct TopicOf<poise_wire_TransitionBatch> {
  static constexpr const char* kName = "poise_transitions";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_TransitionBatch_desc; }
  static constexpr TopicQos kQos = TopicQos::kTransitions;
};
template <>
struct TopicOf<poise_wire_PolicyWeights> {
  static constexpr const char* kName = "poise_policy_weights";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_PolicyWeights_desc; }
  static constexpr TopicQos kQos = TopicQos::kPolicyWeights;
};
template <>
struct TopicOf<poise_wire_FlowControl> {
  static constexpr const char* kName = "poise_flow";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_FlowControl_desc; }
  static constexpr TopicQos kQos = TopicQos::kPolicyWeights;  // latest state, late joiners get it
};
template <>
struct TopicOf<poise_wire_Heartbeat> {
  static constexpr const char* kName = "poise_stats";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_Heartbeat_desc; }
  static constexpr TopicQos kQos = TopicQos::kStats;
};
template <>
struct TopicOf<poise_wire_PriorityUpdate> {
  static constexpr const char* kName = "poise_priorities";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_PriorityUpdate_desc; }
  static constexpr TopicQos kQos = TopicQos::kRequestReply;
};
template <>
struct TopicOf<poise_wire_SampleRequest> {
  static constexpr const char* kName = "poise_sample_request";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_SampleRequest_desc; }
  static constexpr TopicQos kQos = TopicQos::kRequestReply;
};
template <>
struct TopicOf<poise_wire_SampleReply> {
  static constexpr const char* kName = "poise_sample_reply";
  static const dds_topic_descriptor_t* descriptor() { return &poise_wire_SampleReply_desc; }
  static constexpr TopicQos kQos = TopicQos::kRequestReply;
};

// "DDS_RETCODE_TIMEOUT (-10)" and the like, for messages.
std::string retcodeName(dds_return_t rc);

class Participant {
 public:
  static Result<std::unique_ptr<Participant>> create(uint32_t domain_id, const NetworkConfig& network = {});
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  dds_entity_t handle() const { return participant_; }
  uint32_t domainId() const { return domain_id_; }

 private:
  Participant() = default;
  uint32_t domain_id_ = 0;
  dds_entity_t domain_ = 0;       // > 0 when this object created the domain (and deletes it)
  dds_entity_t participant_ = 0;
};

class Writer {
 public:
  static Result<std::unique_ptr<Writer>> create(Participant& participant, const char* topic_name,
                                                const dds_topic_descriptor_t* descriptor, TopicQos qos);
  template <typename Wire>
  static Result<std::unique_ptr<Writer>> create(Participant& participant) {
    return create(participant, TopicOf<Wire>::kName, TopicOf<Wire>::descriptor(), TopicOf<Wire>::kQos);
  }
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Serialises and sends one sample of this writer's type (the caller keeps ownership of it).
  // kTransitions: blocks up to kTransitionsMaxBlocking when the history is full, then returns
  // kDeadlineExceeded.
  Status write(const void* sample);
  // Readers currently matched (0 when none or on error).
  int matchedReaders() const;
  // Blocks until at least `count` readers are matched or the timeout passes (kDeadlineExceeded).
  Status waitForReaders(int count, std::chrono::milliseconds timeout);
  // Blocks until every matched reliable reader acknowledged everything written, or the timeout.
  Status waitForAcks(std::chrono::milliseconds timeout);
  const std::string& topicName() const { return topic_name_; }

 private:
  Writer() = default;
  std::string topic_name_;
  dds_entity_t topic_ = 0, writer_ = 0, waitset_ = 0;
};

// Reader-only adjustments of a topic's QoS: skip this participant's own samples, and keep the last
// `depth` samples per instance instead of the topic's history (0: the topic's).
struct ReaderOptions {
  bool ignore_local = false;
  int depth = 0;
};

class Reader {
 public:
  static Result<std::unique_ptr<Reader>> create(Participant& participant, const char* topic_name,
                                                const dds_topic_descriptor_t* descriptor, TopicQos qos, ReaderOptions options = {});
  template <typename Wire>
  static Result<std::unique_ptr<Reader>> create(Participant& participant, ReaderOptions options = {}) {
    return create(participant, TopicOf<Wire>::kName, TopicOf<Wire>::descriptor(), TopicOf<Wire>::kQos, options);
  }
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  // Waits up to `timeout` for data (a WaitSet on a read condition and the cancel guard), then
  // takes up to max_samples and calls on_sample for each valid one (the sample is a loan, valid
  // only during the call). Returns how many were passed to on_sample: 0 on timeout or after
  // cancel(). Errors name the topic.
  Result<int> takeEach(std::chrono::milliseconds timeout, int max_samples,
                       const std::function<void(const void* sample)>& on_sample);
  template <typename Wire>
  Result<int> takeEach(std::chrono::milliseconds timeout, int max_samples, const std::function<void(const Wire&)>& on_sample) {
    return takeEach(timeout, max_samples, [&](const void* s) { on_sample(*static_cast<const Wire*>(s)); });
  }
  // Wakes a takeEach() in progress; later calls return 0 at once. Thread-safe, idempotent.
  void cancel();
  bool cancelled() const;
  // Writers currently matched (0 when none or on error).
  int matchedWriters() const;
  const std::string& topicName() const { return topic_name_; }

 private:
  Reader() = default;
  std::string topic_name_;
  dds_entity_t topic_ = 0, reader_ = 0, read_condition_ = 0, guard_ = 0, waitset_ = 0;
  std::vector<void*> loans_;
  std::vector<dds_sample_info_t> infos_;
};

}  // namespace poise::dds
