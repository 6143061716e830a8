// Heartbeats: the one place the service processes (replay, learner, actors) build and publish
// their stats/heartbeat message (best-effort, keep-last 1). Thread-compatible: call it from the one
// thread that owns the writer.
#pragma once

#include <cstdint>
#include <string>

#include "common/status.h"
#include "proto/dds_transport.h"

namespace poise {

// Milliseconds since the Unix epoch (wall clock, for humans correlating logs).
int64_t unixTimeMs();

Status publishHeartbeat(dds::Writer& writer, const std::string& role, uint32_t id, uint64_t fingerprint, uint64_t sequence_number,
                        const std::string& stats_json);

}  // namespace poise
