#include "proto/dds_network.h"

#include <algorithm>
#include <cctype>
#include <cstdio>

namespace poise::dds {
namespace {

std::string trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

bool isIpv4(const std::string& s) {
  int parts = 0;
  size_t i = 0;
  while (i <= s.size()) {
    size_t j = s.find('.', i);
    if (j == std::string::npos) j = s.size();
    const std::string part = s.substr(i, j - i);
    if (part.empty() || part.size() > 3 || !std::all_of(part.begin(), part.end(), ::isdigit) || std::stoi(part) > 255) return false;
    ++parts;
    i = j + 1;
  }
  return parts == 4;
}

// Host names per RFC 1123: letters, digits, '-' and '.', no leading '-' or '.'; nothing that could
// break out of an XML attribute.
bool isHostName(const std::string& s) {
  if (s.empty() || s.size() > 253 || s.front() == '-' || s.front() == '.') return false;
  // Digits and dots only is an address attempt (a top-level domain is never numeric).
  if (std::all_of(s.begin(), s.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)) || c == '.'; })) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.'; });
}

bool isInterfaceName(const std::string& s) {
  if (s.empty() || s.size() > 15) return false;  // IFNAMSIZ - 1
  return std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || c == '@';
  });
}

}  // namespace

void NetworkConfig::bind(ConfigBinder& b, const std::string& p) {
  b.bind(p + "interface", &interface);
  b.bind(p + "peers", &peers);
  b.bind(p + "multicast", &multicast);
  b.bind(p + "lease_duration_s", &lease_duration_s);
  b.bind(p + "whc_high_kib", &whc_high_kib);
  b.bind(p + "max_participant_index", &max_participant_index);
}

std::vector<std::string> peersOf(const NetworkConfig& config) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i <= config.peers.size()) {
    size_t j = config.peers.find(',', i);
    if (j == std::string::npos) j = config.peers.size();
    const std::string peer = trim(config.peers.substr(i, j - i));
    if (!peer.empty()) out.push_back(peer);
    i = j + 1;
  }
  return out;
}

Status NetworkConfig::validate() const {
  if (!isIpv4(interface) && !isInterfaceName(interface))
    return invalidArgument("dds.interface: expected an interface name (e.g. eth0) or its IPv4 address, got '" + interface + "'");
  const std::vector<std::string> list = peersOf(*this);
  if (list.empty() && !multicast) return invalidArgument("dds.peers: empty, and dds.multicast is off: nothing could be discovered");
  if (list.size() > 64) return invalidArgument("dds.peers: at most 64 peers, got " + std::to_string(list.size()));
  for (const std::string& peer : list)
    if (!isIpv4(peer) && !isHostName(peer))
      return invalidArgument("dds.peers: '" + peer + "' is neither an IPv4 address nor a host name");
  if (!(lease_duration_s >= 1.0 && lease_duration_s <= 3600.0))
    return invalidArgument("dds.lease_duration_s: must be in [1, 3600], got " + std::to_string(lease_duration_s));
  if (whc_high_kib < 64 || whc_high_kib > (1 << 20))
    return invalidArgument("dds.whc_high_kib: must be in [64, 1048576], got " + std::to_string(whc_high_kib));
  if (max_participant_index < 0 || max_participant_index > 60)
    return invalidArgument("dds.max_participant_index: must be in [0, 60] (higher indices overflow the port range on high domains), got " +
                           std::to_string(max_participant_index));
  return Status::Ok();
}

std::string describe(const NetworkConfig& c) {
  char tail[96];
  std::snprintf(tail, sizeof tail, ", lease %g s, whc %d KiB, index <= %d", c.lease_duration_s, c.whc_high_kib, c.max_participant_index);
  return "interface " + c.interface + ", peers " + (c.peers.empty() ? "none" : c.peers) + (c.multicast ? ", multicast" : "") + tail;
}

std::string cycloneXml(const NetworkConfig& c) {
  std::string xml = "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface ";
  xml += (isIpv4(c.interface) ? "address=\"" : "name=\"") + c.interface + "\"/></Interfaces>";
  xml += std::string("<AllowMulticast>") + (c.multicast ? "true" : "false") + "</AllowMulticast></General>";
  xml += "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>" + std::to_string(c.max_participant_index) +
         "</MaxAutoParticipantIndex>";
  const std::vector<std::string> list = peersOf(c);
  if (!list.empty()) {
    xml += "<Peers>";
    for (const std::string& peer : list) xml += "<Peer Address=\"" + peer + "\"/>";
    xml += "</Peers>";
  }
  char lease[32];
  std::snprintf(lease, sizeof lease, "%gs", c.lease_duration_s);
  xml += std::string("<LeaseDuration>") + lease + "</LeaseDuration></Discovery>";
  // WhcHighInit too: with the adaptive watermark (Cyclone's default) a writer starts at 30 KiB and
  // only grows towards WhcHigh, which on a slow link it never reaches.
  const std::string whc = std::to_string(c.whc_high_kib) + "KiB";
  xml += "<Internal><Watermarks><WhcHigh>" + whc + "</WhcHigh><WhcHighInit>" + whc + "</WhcHighInit></Watermarks></Internal>";
  xml += "</Domain></CycloneDDS>";
  return xml;
}

Status loadNetworkConfig(const std::string& yaml_path, std::vector<std::string>* assignments, NetworkConfig* out) {
  ConfigBinder b;
  out->bind(b);
  if (!yaml_path.empty()) POISE_RETURN_IF_ERROR(b.loadYamlFile(yaml_path, {"dds"}).withContext(kNetworkConfigFlag));
  std::vector<std::string> rest;
  for (const std::string& a : *assignments) {
    if (a.rfind("dds.", 0) == 0) {
      POISE_RETURN_IF_ERROR(b.setAssignment(a));
    } else {
      rest.push_back(a);
    }
  }
  *assignments = std::move(rest);
  return out->validate();
}

}  // namespace poise::dds
