#include "proto/dds_transport.h"

#include <cstdio>
#include <cstdlib>
#include <mutex>

namespace poise::dds {
namespace {

using Clock = std::chrono::steady_clock;

dds_duration_t toDuration(std::chrono::milliseconds ms) { return ms.count() <= 0 ? 0 : DDS_MSECS(ms.count()); }

Status ddsError(const std::string& what, dds_return_t rc) {
  const StatusCode code = rc == DDS_RETCODE_TIMEOUT ? StatusCode::kDeadlineExceeded : StatusCode::kUnavailable;
  return {code, what + ": " + retcodeName(rc)};
}

// The QoS of DESIGN.md section 2, for topic, writer and reader alike.
dds_qos_t* makeQos(TopicQos kind) {
  dds_qos_t* q = dds_create_qos();
  switch (kind) {
    case TopicQos::kTransitions:
      dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, toDuration(kTransitionsMaxBlocking));
      dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
      dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
      dds_qset_resource_limits(q, kTransitionQueueDepth, DDS_LENGTH_UNLIMITED, kTransitionQueueDepth);
      break;
    case TopicQos::kPolicyWeights:
      dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
      dds_qset_durability(q, DDS_DURABILITY_TRANSIENT_LOCAL);
      dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 1);
      break;
    case TopicQos::kStats:
      dds_qset_reliability(q, DDS_RELIABILITY_BEST_EFFORT, 0);
      dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
      dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 1);
      break;
    case TopicQos::kRequestReply:
      dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
      dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
      dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
      dds_qset_resource_limits(q, 64, DDS_LENGTH_UNLIMITED, 64);
      break;
  }
  return q;
}

struct QosHolder {
  explicit QosHolder(TopicQos kind) : qos(makeQos(kind)) {}
  ~QosHolder() { dds_delete_qos(qos); }
  dds_qos_t* qos;
};

void deleteIfSet(dds_entity_t& e) {
  if (e > 0) dds_delete(e);
  e = 0;
}

}  // namespace

std::string retcodeName(dds_return_t rc) { return std::string(dds_strretcode(rc)) + " (" + std::to_string(rc) + ")"; }

Result<std::unique_ptr<Participant>> Participant::create(uint32_t domain_id, const NetworkConfig& network) {
  if (domain_id > 232) return invalidArgument("dds.domain: " + std::to_string(domain_id) + " is out of range [0, 232]");
  std::unique_ptr<Participant> p(new Participant());
  p->domain_id_ = domain_id;
  const char* uri = std::getenv("CYCLONEDDS_URI");
  if (uri == nullptr || uri[0] == '\0') {
    POISE_RETURN_IF_ERROR(network.validate());
    const std::string xml = cycloneXml(network);
    const dds_entity_t d = dds_create_domain(domain_id, xml.c_str());
    if (d > 0) {
      p->domain_ = d;
      std::fprintf(stderr, "dds: domain %u, %s\n", domain_id, describe(network).c_str());
    } else if (d != DDS_RETCODE_PRECONDITION_NOT_MET) {  // already created in this process: reuse it
      return ddsError("dds domain " + std::to_string(domain_id) + ": dds_create_domain (interface " + network.interface + ", peers " +
                          network.peers + ")",
                      d);
    }
  } else {
    static std::once_flag said;
    std::call_once(said, [&] { std::fprintf(stderr, "dds: CYCLONEDDS_URI is set: Cyclone reads it; the dds.* settings are not used\n"); });
  }
  const dds_entity_t part = dds_create_participant(domain_id, nullptr, nullptr);
  if (part < 0) return ddsError("dds domain " + std::to_string(domain_id) + ": dds_create_participant", part);
  p->participant_ = part;
  return p;
}

Participant::~Participant() {
  deleteIfSet(participant_);
  deleteIfSet(domain_);
}

// ---- Writer ----

Result<std::unique_ptr<Writer>> Writer::create(Participant& participant, const char* topic_name,
                                               const dds_topic_descriptor_t* descriptor, TopicQos kind) {
  std::unique_ptr<Writer> w(new Writer());
  w->topic_name_ = topic_name;
  QosHolder qos(kind);
  w->topic_ = dds_create_topic(participant.handle(), descriptor, topic_name, qos.qos, nullptr);
  if (w->topic_ < 0) {
    const dds_return_t rc = w->topic_;
    w->topic_ = 0;
    return ddsError(std::string(topic_name) + ": dds_create_topic", rc);
  }
  w->writer_ = dds_create_writer(participant.handle(), w->topic_, qos.qos, nullptr);
  if (w->writer_ < 0) {
    const dds_return_t rc = w->writer_;
    w->writer_ = 0;
    return ddsError(std::string(topic_name) + ": dds_create_writer", rc);
  }
  dds_return_t rc = dds_set_status_mask(w->writer_, DDS_PUBLICATION_MATCHED_STATUS);
  if (rc < 0) return ddsError(std::string(topic_name) + ": dds_set_status_mask", rc);
  w->waitset_ = dds_create_waitset(participant.handle());
  if (w->waitset_ < 0) {
    rc = w->waitset_;
    w->waitset_ = 0;
    return ddsError(std::string(topic_name) + ": dds_create_waitset", rc);
  }
  rc = dds_waitset_attach(w->waitset_, w->writer_, w->writer_);
  if (rc < 0) return ddsError(std::string(topic_name) + ": dds_waitset_attach", rc);
  return w;
}

Writer::~Writer() {
  deleteIfSet(waitset_);
  deleteIfSet(writer_);
  deleteIfSet(topic_);
}

Status Writer::write(const void* sample) {
  const dds_return_t rc = dds_write(writer_, sample);
  if (rc < 0) return ddsError(topic_name_ + ": dds_write", rc);
  return Status::Ok();
}

int Writer::matchedReaders() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(writer_, &st) < 0) return 0;
  return static_cast<int>(st.current_count);
}

Status Writer::waitForReaders(int count, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (matchedReaders() < count) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0)
      return {StatusCode::kDeadlineExceeded, topic_name_ + ": " + std::to_string(matchedReaders()) + " of " + std::to_string(count) +
                                                 " readers matched after " + std::to_string(timeout.count()) + " ms"};
    const dds_return_t rc = dds_waitset_wait(waitset_, nullptr, 0, toDuration(left));
    if (rc < 0) return ddsError(topic_name_ + ": dds_waitset_wait", rc);
  }
  return Status::Ok();
}

Status Writer::waitForAcks(std::chrono::milliseconds timeout) {
  const dds_return_t rc = dds_wait_for_acks(writer_, toDuration(timeout));
  if (rc < 0) return ddsError(topic_name_ + ": dds_wait_for_acks", rc);
  return Status::Ok();
}

// ---- Reader ----

Result<std::unique_ptr<Reader>> Reader::create(Participant& participant, const char* topic_name,
                                               const dds_topic_descriptor_t* descriptor, TopicQos kind, ReaderOptions options) {
  std::unique_ptr<Reader> r(new Reader());
  r->topic_name_ = topic_name;
  const std::string name(topic_name);
  QosHolder qos(kind);
  auto fail = [&](const char* what, dds_entity_t& e) -> Status {
    const dds_return_t rc = e;
    e = 0;
    return ddsError(name + ": " + what, rc);
  };
  r->topic_ = dds_create_topic(participant.handle(), descriptor, topic_name, qos.qos, nullptr);
  if (r->topic_ < 0) return fail("dds_create_topic", r->topic_);
  if (options.ignore_local) dds_qset_ignorelocal(qos.qos, DDS_IGNORELOCAL_PARTICIPANT);
  if (options.depth > 0) dds_qset_history(qos.qos, DDS_HISTORY_KEEP_LAST, options.depth);
  r->reader_ = dds_create_reader(participant.handle(), r->topic_, qos.qos, nullptr);
  if (r->reader_ < 0) return fail("dds_create_reader", r->reader_);
  r->read_condition_ = dds_create_readcondition(r->reader_, DDS_ANY_STATE);
  if (r->read_condition_ < 0) return fail("dds_create_readcondition", r->read_condition_);
  r->guard_ = dds_create_guardcondition(participant.handle());
  if (r->guard_ < 0) return fail("dds_create_guardcondition", r->guard_);
  r->waitset_ = dds_create_waitset(participant.handle());
  if (r->waitset_ < 0) return fail("dds_create_waitset", r->waitset_);
  dds_return_t rc = dds_waitset_attach(r->waitset_, r->read_condition_, r->read_condition_);
  if (rc >= 0) rc = dds_waitset_attach(r->waitset_, r->guard_, r->guard_);
  if (rc < 0) return ddsError(name + ": dds_waitset_attach", rc);
  return r;
}

Reader::~Reader() {
  deleteIfSet(waitset_);
  deleteIfSet(guard_);
  deleteIfSet(read_condition_);
  deleteIfSet(reader_);
  deleteIfSet(topic_);
}

void Reader::cancel() { dds_set_guardcondition(guard_, true); }

bool Reader::cancelled() const {
  bool triggered = false;
  dds_read_guardcondition(guard_, &triggered);
  return triggered;
}

int Reader::matchedWriters() const {
  dds_subscription_matched_status_t st{};
  if (dds_get_subscription_matched_status(reader_, &st) < 0) return 0;
  return static_cast<int>(st.current_count);
}

Result<int> Reader::takeEach(std::chrono::milliseconds timeout, int max_samples,
                             const std::function<void(const void* sample)>& on_sample) {
  if (max_samples <= 0) return invalidArgument(topic_name_ + ": takeEach max_samples must be > 0");
  if (cancelled()) return 0;
  if (static_cast<int>(loans_.size()) < max_samples) {
    loans_.resize(max_samples);
    infos_.resize(max_samples);
  }
  auto takeNow = [&]() -> dds_return_t {
    for (int i = 0; i < max_samples; ++i) loans_[i] = nullptr;
    return dds_take(reader_, loans_.data(), infos_.data(), static_cast<size_t>(max_samples), static_cast<uint32_t>(max_samples));
  };
  dds_return_t n = takeNow();
  if (n == 0) {
    const dds_return_t rc = dds_waitset_wait(waitset_, nullptr, 0, toDuration(timeout));
    if (rc < 0) return ddsError(topic_name_ + ": dds_waitset_wait", rc);
    if (rc == 0 || cancelled()) return 0;
    n = takeNow();
  }
  if (n < 0) return ddsError(topic_name_ + ": dds_take", n);
  int valid = 0;
  for (int i = 0; i < n; ++i) {
    if (!infos_[i].valid_data) continue;
    on_sample(loans_[i]);
    ++valid;
  }
  if (n > 0) dds_return_loan(reader_, loans_.data(), n);
  return valid;
}

}  // namespace poise::dds
