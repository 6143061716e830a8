#include "actor/policy_wire.h"

#include <string>

#include "proto/wire_convert.h"

namespace poise::wire {

uint64_t wireFingerprintOf(const PolicyMeta& meta) {
  return wireFingerprint(meta.robot_fingerprint, meta.state_layout, meta.state_size, meta.action_size);
}

void weightsToWire(const std::vector<uint8_t>& encoded, const PolicyMeta& meta, uint64_t learner_updates,
                   poise_wire_PolicyWeights* out) {
  WeightsEnvelope envelope;
  envelope.version = meta.version;
  envelope.learner_updates = learner_updates;
  envelope.payload = encoded.data();
  envelope.payload_size = encoded.size();
  weightsEnvelopeToWire(envelope, wireFingerprintOf(meta), out);
}

Result<Policy> policyFromWire(const poise_wire_PolicyWeights& msg, uint64_t expected_fingerprint, uint64_t robot_fingerprint,
                              int state_size, int action_size) {
  auto envelope = weightsEnvelopeFromWire(msg, expected_fingerprint);
  if (!envelope.ok()) return envelope.status();
  const std::vector<uint8_t> bytes(envelope->payload, envelope->payload + envelope->payload_size);
  auto p = decodePolicy(bytes, "weights v" + std::to_string(envelope->version), robot_fingerprint, state_size);
  if (!p.ok()) return p.status().withContext("PolicyWeights.policy");
  if (p->actionSize() != action_size)
    return invalidArgument("PolicyWeights.policy: action_size " + std::to_string(p->actionSize()) + ", expected " +
                           std::to_string(action_size));
  if (p->meta().version != envelope->version)
    return invalidArgument("PolicyWeights.version: " + std::to_string(envelope->version) + " but the policy says " +
                           std::to_string(p->meta().version));
  return p;
}

}  // namespace poise::wire
