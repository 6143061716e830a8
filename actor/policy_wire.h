// Policy weights on the DDS weights topic: a whole PolicyWeights message from a policy, and a
// decoded, checked Policy from one. The envelope (format version, fingerprint, payload) is
// proto/wire_convert.h's; this adds what only the policy layer knows: how the payload encodes a
// policy (actor/policy.h) and which fingerprint a policy travels under.
//
// Contract:
// - wireFingerprintOf(meta) = wire::wireFingerprint of the meta's robot fingerprint, state layout,
//   state and action sizes: what a receiver computes from its own config to accept the weights.
// - weightsToWire() points into `encoded` (it must outlive the write).
// - policyFromWire() checks the envelope, decodes the payload (decodePolicy checks the robot
//   fingerprint and state size), then the action size and that the message's version is the
//   policy's. Errors name the field ("PolicyWeights.policy: ..."), as the other converters' do.
// - No state, thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "actor/policy.h"
#include "common/status.h"
#include "poise_wire.h"

namespace poise::wire {

uint64_t wireFingerprintOf(const PolicyMeta& meta);

// `encoded` holds encodePolicy(policy) bytes; version and fingerprint come from the policy's meta.
void weightsToWire(const std::vector<uint8_t>& encoded, const PolicyMeta& meta, uint64_t learner_updates,
                   poise_wire_PolicyWeights* out);

Result<Policy> policyFromWire(const poise_wire_PolicyWeights& msg, uint64_t expected_fingerprint, uint64_t robot_fingerprint,
                              int state_size, int action_size);

}  // namespace poise::wire
