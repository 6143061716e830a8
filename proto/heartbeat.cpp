#include "proto/heartbeat.h"

#include <chrono>

#include "proto/wire_convert.h"

namespace poise {

int64_t unixTimeMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

Status publishHeartbeat(dds::Writer& writer, const std::string& role, uint32_t id, uint64_t fingerprint, uint64_t sequence_number,
                        const std::string& stats_json) {
  wire::HeartbeatInfo info;
  info.role = role;
  info.id = id;
  info.fingerprint = fingerprint;
  info.sequence_number = sequence_number;
  info.unix_time_ms = unixTimeMs();
  info.stats_json = stats_json;
  poise_wire_Heartbeat msg;
  wire::heartbeatToWire(info, &msg);
  return writer.write(&msg);
}

}  // namespace poise
