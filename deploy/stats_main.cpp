// poise-stats (`poise stats`): one summary of a training service spread over any number of hosts.
// It joins the DDS domain with the same network settings as the processes, listens to the
// heartbeat topic (every replay, learner and actor publishes its stats there once a second) for
// --seconds, and prints one JSON object: each process's latest stats with its age, and per actor the
// accounting published = received (by the replay) + unmatched (counted by the actor) + in flight
// or lost, the one figure that says whether transitions went missing. Exit 0 when it heard at
// least one process, 1 when it heard none, 2 on bad flags.
#include <chrono>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "common/cli_flags.h"
#include "proto/dds_network.h"
#include "proto/dds_transport.h"
#include "proto/heartbeat.h"
#include "proto/wire_convert.h"

namespace {

constexpr const char* kUsage =
    "usage: poise stats [--domain D] [--seconds 3] [--out FILE] [--dds-interface IF] [--dds-peers A,B,...]\n"
    "                   [--dds-config YAML] [--set dds.KEY=V]\n"
    "  listens to every process's heartbeat on the domain and prints one JSON summary\n";

int fail(const std::string& message) {
  std::fprintf(stderr, "poise stats: error: %s\n%s", message.c_str(), kUsage);
  return poise::cli::kExitBadInput;
}

struct Heard {
  nlohmann::json stats;
  int64_t unix_time_ms = 0;
};

}  // namespace

int main(int argc, char** argv) {
  using namespace poise;
  if (cli::wantsHelp(argc, argv)) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  auto args = cli::parseProcessFlags(argc, argv, {"--domain", "--seconds", "--out", dds::kNetworkConfigFlag}, dds::networkFlagAliases());
  if (!args.ok()) return fail(args.status().message());
  const cli::Flags& flags = args->flags;
  auto domain = flags.getIntInRange("--domain", 0, 232, 0);
  if (!domain.ok()) return fail(domain.status().message());
  auto seconds = flags.getDouble("--seconds", 3.0);
  if (!seconds.ok()) return fail(seconds.status().message());
  if (!(*seconds > 0 && *seconds <= 600)) return fail("--seconds: must be in (0, 600]");
  std::vector<std::string> sets = args->assignments;
  dds::NetworkConfig network;
  if (Status st = dds::loadNetworkConfig(flags.get(dds::kNetworkConfigFlag), &sets, &network); !st.ok()) return fail(st.message());
  if (!sets.empty()) return fail("--set " + sets.front() + ": only dds.* keys apply to poise stats");

  auto participant = dds::Participant::create(static_cast<uint32_t>(*domain), network);
  if (!participant.ok()) return fail(participant.status().message());
  auto reader = dds::Reader::create<poise_wire_Heartbeat>(**participant, dds::ReaderOptions{true, 1});
  if (!reader.ok()) return fail(reader.status().message());

  // Latest heartbeat per (role, id).
  std::map<std::pair<std::string, uint32_t>, Heard> heard;
  uint64_t malformed = 0;
  const std::function<void(const poise_wire_Heartbeat&)> on_heartbeat = [&](const poise_wire_Heartbeat& m) {
    auto info = wire::heartbeatFromWire(m);
    if (!info.ok()) {
      ++malformed;
      return;
    }
    nlohmann::json j = nlohmann::json::parse(info->stats_json, nullptr, false);
    if (!j.is_object()) {
      ++malformed;
      return;
    }
    Heard& h = heard[{info->role, info->id}];
    if (info->unix_time_ms >= h.unix_time_ms) h = {std::move(j), info->unix_time_ms};
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int64_t>(*seconds * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    auto n = (*reader)->takeEach<poise_wire_Heartbeat>(std::max(left, std::chrono::milliseconds(1)), 64, on_heartbeat);
    if (!n.ok()) {
      std::fprintf(stderr, "poise stats: %s\n", n.status().message().c_str());
      return cli::kExitFailure;
    }
  }

  const int64_t now = unixTimeMs();
  nlohmann::json out = {{"domain", *domain}, {"listened_s", *seconds}, {"network", dds::describe(network)}};
  nlohmann::json replays = nlohmann::json::object(), learners = nlohmann::json::object(), actors = nlohmann::json::object();
  nlohmann::json received = nlohmann::json::object();  // actor id -> transitions, summed over replays
  for (const auto& [key, h] : heard) {
    nlohmann::json entry = h.stats;
    entry["age_s"] = static_cast<double>(now - h.unix_time_ms) / 1000.0;
    const std::string id = std::to_string(key.second);
    if (key.first == "replay") {
      replays[id] = entry;
      if (h.stats.contains("per_actor") && h.stats["per_actor"].is_object())
        for (const auto& [actor, n] : h.stats["per_actor"].items())
          if (n.is_number_unsigned()) received[actor] = received.value(actor, uint64_t{0}) + n.get<uint64_t>();
    } else if (key.first == "learner") {
      learners[id] = entry;
    } else if (key.first == "actor") {
      actors[id] = entry;
    }
  }
  // Per actor: what it published, what the replay(s) took, what it counted as unmatched; the rest
  // is in flight (the stats are up to a second apart) or lost.
  nlohmann::json accounting = nlohmann::json::object();
  uint64_t total_published = 0, total_received = 0, total_unmatched = 0;
  for (const auto& [id, a] : actors.items()) {
    const uint64_t published = a.value("published_transitions", uint64_t{0}), unmatched = a.value("unmatched_transitions", uint64_t{0});
    const uint64_t got = received.value(id, uint64_t{0});
    accounting[id] = {{"origin", a.value("origin", std::string())},
                      {"published", published},
                      {"received", got},
                      {"unmatched", unmatched},
                      {"in_flight_or_lost", static_cast<int64_t>(published) - static_cast<int64_t>(got + unmatched)}};
    total_published += published, total_received += got, total_unmatched += unmatched;
  }
  out["replay"] = replays;
  out["learner"] = learners;
  out["actors"] = actors;
  out["accounting"] = accounting;
  out["totals"] = {{"processes", heard.size()},
                   {"actors", actors.size()},
                   {"published", total_published},
                   {"received", total_received},
                   {"unmatched", total_unmatched},
                   {"malformed_heartbeats", malformed}};
  const std::string text = out.dump(2) + "\n";
  if (flags.has("--out"))
    if (Status st = writeFileAtomically(flags.get("--out"), text); !st.ok()) return fail(st.message());
  std::fputs(text.c_str(), stdout);
  return heard.empty() ? cli::kExitFailure : cli::kExitOk;
}
