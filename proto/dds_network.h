// DdsNetwork: where a process's DDS participants talk (the interface, the unicast peers) and the
// Cyclone settings a real network needs, as a config struct every process and the launcher take
// (`--dds-interface`, `--dds-peers`, `--dds-config FILE` with a `dds:` section, `--set dds.KEY=V`).
// The Cyclone XML is generated from it; a set CYCLONEDDS_URI replaces all of it (Cyclone reads the
// URI and these settings are ignored, said once on stderr).
//
// Contract:
// - Defaults are loopback: interface `lo`, peer 127.0.0.1, no multicast. The other defaults are
//   chosen to survive a real network (docs/distributed.md, "Across hosts"):
//     lease_duration_s 60   a participant is declared gone only after 60 s of silence, so a link
//                           down for 10 s loses no match (Cyclone's 10 s default expired and
//                           discarded what was in flight);
//     whc_high_kib 8192     the writer history may hold 8 MiB unacknowledged before a write
//                           blocks (Cyclone's 500 KiB stalled ~410 KB sample replies on a 20 ms
//                           link);
//     max_participant_index 60  participants per host and domain (Cyclone's 9 stopped the tenth);
//                           60 is the largest whose unicast ports stay below 65536 on domain 232.
// - validate() names the field: an interface name or IPv4 address, peers as a comma-separated
//   list of IPv4 addresses or host names (at most 64), a lease in [1, 3600] s, watermarks in
//   [64 KiB, 1 GiB], the index in [0, 60].
// - cycloneXml() is a pure function of the config; no DDS call, no I/O.
// - peersOf() splits `peers` (trimmed, empty entries dropped).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "common/config.h"
#include "common/status.h"

namespace poise::dds {

struct NetworkConfig {
  std::string interface = "lo";     // dds.interface: a network interface name (eth0, veth1) or its IPv4 address
  std::string peers = "127.0.0.1";  // dds.peers: comma-separated unicast discovery peers (addresses or host names)
  bool multicast = false;           // dds.multicast: also discover by multicast (off: unicast peers only)
  double lease_duration_s = 60.0;   // dds.lease_duration_s
  int whc_high_kib = 8192;          // dds.whc_high_kib: writer history high-water mark
  int max_participant_index = 60;   // dds.max_participant_index

  void bind(ConfigBinder& b, const std::string& prefix = "dds.");
  Status validate() const;
  bool operator==(const NetworkConfig&) const = default;
};

std::vector<std::string> peersOf(const NetworkConfig& config);

// One line for logs: "interface lo, peers 127.0.0.1, lease 60 s, whc 8192 KiB, index <= 60".
std::string describe(const NetworkConfig& config);

// The Cyclone configuration for `config` (must validate()).
std::string cycloneXml(const NetworkConfig& config);

// The network part of a process's command line: `yaml_path`'s `dds:` section (if a path is
// given), then every "dds.*" entry of `assignments` (which are removed from it, so the rest can go
// to the process's own binder). Validates.
Status loadNetworkConfig(const std::string& yaml_path, std::vector<std::string>* assignments, NetworkConfig* out);

// Flags every process takes for it, as {flag, config key} aliases (cli::parseProcessFlags), and
// the plain flag naming a YAML file with a `dds:` section.
inline const std::vector<std::pair<std::string, std::string>>& networkFlagAliases() {
  static const std::vector<std::pair<std::string, std::string>> kAliases = {{"--dds-interface", "dds.interface"},
                                                                             {"--dds-peers", "dds.peers"}};
  return kAliases;
}
inline constexpr const char* kNetworkConfigFlag = "--dds-config";
// A process's own {flag, key} aliases followed by the network ones.
inline std::vector<std::pair<std::string, std::string>> withNetworkFlagAliases(std::vector<std::pair<std::string, std::string>> aliases) {
  aliases.insert(aliases.end(), networkFlagAliases().begin(), networkFlagAliases().end());
  return aliases;
}

}  // namespace poise::dds
