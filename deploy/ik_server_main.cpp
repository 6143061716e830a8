// poise-ik-server: parses flags, builds an IkServer (deploy/ik_server.h), prints the bound address
// on one stdout line ("listening on HOST:PORT"), serves until SIGINT / SIGTERM, shuts down.
#include <cstdio>
#include <string>

#include "common/atomic_file.h"
#include "common/cli_flags.h"
#include "common/shutdown_signal.h"
#include "deploy/ik_server.h"

namespace {

constexpr const char* kUsage =
    "usage: poise-ik-server [--robot CFG] [--policy FILE|none] [--listen HOST:PORT] [--port N]\n"
    "                       [--tls-cert PEM --tls-key PEM] [--token T | --token-file FILE]\n"
    "                       [--policy-watch] [--follow-training [--follow-any]] [--domain D] [--threads N] [--max-batch N]\n"
    "                       [--max-reflection-streams 16] [--reflection-idle-ms 30000]\n"
    "                       [--insecure]   (needed to serve a non-loopback address without TLS and a token)\n"
    "                       [--dds-interface IF] [--dds-peers A,B,...] [--dds-config YAML] [--set dds.KEY=V]\n"
    "  defaults: the shipped robot and models/poise_fast_policy.bin, 127.0.0.1:50051 (--port 0: any free port)\n";

// One line naming the flag or file (and the usage after a flag error); exit 2 for bad input, 1 else.
int fail(const poise::Status& st, bool with_usage = false) {
  std::fprintf(stderr, "poise-ik-server: error: %s\n%s", st.message().c_str(), with_usage ? kUsage : "");
  // A corrupt file (kDataLoss) is bad input like a missing one: 2, as for every poise program.
  const poise::StatusCode c = st.code();
  return c == poise::StatusCode::kInvalidArgument || c == poise::StatusCode::kNotFound || c == poise::StatusCode::kDataLoss
             ? poise::cli::kExitBadInput
             : poise::cli::kExitFailure;
}

// Replaces the port of HOST:PORT (IPv6 "[::1]:50051" included).
std::string withPort(const std::string& listen, int port) {
  const size_t colon = listen.rfind(':');
  return (colon == std::string::npos ? listen : listen.substr(0, colon)) + ":" + std::to_string(port);
}

}  // namespace

int main(int argc, char** argv) {
  using poise::cli::Flags;
  Flags flags({"--robot", "--policy", "--listen", "--port", "--tls-cert", "--tls-key", "--token", "--token-file", "--domain", "--threads",
               "--max-batch", "--max-reflection-streams", "--reflection-idle-ms", "--dds-interface", "--dds-peers",
               poise::dds::kNetworkConfigFlag},
              {"--set"}, {"--policy-watch", "--follow-training", "--follow-any", "--insecure", "--help"});
  if (poise::Status st = flags.parse(argc, argv, 1); !st.ok()) return fail(st, true);
  if (flags.has("--help")) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  if (!flags.positional().empty()) return fail(poise::invalidArgument("unexpected argument '" + flags.positional()[0] + "'"), true);
  poise::ikrpc::IkServerConfig cfg;
  cfg.robot_path = flags.get("--robot");
  cfg.policy_path = flags.get("--policy");
  cfg.listen = flags.get("--listen", cfg.listen);
  cfg.tls_cert_file = flags.get("--tls-cert");
  cfg.tls_key_file = flags.get("--tls-key");
  cfg.policy_watch = flags.has("--policy-watch");
  cfg.follow_training = flags.has("--follow-training");
  cfg.follow_any = flags.has("--follow-any");
  cfg.insecure = flags.has("--insecure");
  // The DDS network of --follow-training: its flags, then --set dds.* (the server has no other keys).
  std::vector<std::string> network_sets = flags.configAssignments(poise::dds::networkFlagAliases());
  for (const std::string& s : flags.all("--set")) network_sets.push_back(s);
  if (poise::Status st = poise::dds::loadNetworkConfig(flags.get(poise::dds::kNetworkConfigFlag), &network_sets, &cfg.network); !st.ok())
    return fail(st);
  if (!network_sets.empty()) return fail(poise::invalidArgument("--set " + network_sets.front() + ": only dds.* keys apply to poise-ik-server"));
  auto port = flags.getInt("--port", -1), domain = flags.getInt("--domain", 0), threads = flags.getInt("--threads", 0),
       max_batch = flags.getInt("--max-batch", cfg.max_batch), max_streams = flags.getInt("--max-reflection-streams", cfg.max_reflection_streams),
       idle_ms = flags.getInt("--reflection-idle-ms", static_cast<int>(cfg.reflection_idle.count()));
  for (const auto* r : {&port, &domain, &threads, &max_batch, &max_streams, &idle_ms})
    if (!r->ok()) return fail(r->status());
  if (flags.has("--port")) {
    if (*port < 0 || *port > 65535) return fail(poise::invalidArgument("--port: must be in [0, 65535]"));
    cfg.listen = withPort(cfg.listen, *port);
  }
  if (*domain < 0) return fail(poise::invalidArgument("--domain: must be in [0, 232]"));
  cfg.domain_id = static_cast<uint32_t>(*domain);
  cfg.threads = *threads;
  cfg.max_batch = *max_batch;
  cfg.max_reflection_streams = *max_streams;
  cfg.reflection_idle = std::chrono::milliseconds(*idle_ms);
  if (flags.has("--token") && flags.has("--token-file")) return fail(poise::invalidArgument("--token and --token-file: give one"));
  cfg.token = flags.get("--token");
  if (flags.has("--token-file")) {
    auto text = poise::readWholeFile(flags.get("--token-file"));
    if (!text.ok()) return fail(text.status().withContext("--token-file"));
    cfg.token = *text;
    while (!cfg.token.empty() && (cfg.token.back() == '\n' || cfg.token.back() == '\r' || cfg.token.back() == ' ')) cfg.token.pop_back();
    if (cfg.token.empty()) return fail(poise::invalidArgument("--token-file: " + flags.get("--token-file") + " is empty"));
  }
  if (flags.has("--token") && cfg.token.empty()) return fail(poise::invalidArgument("--token: empty"));

  auto signal = poise::ShutdownSignal::create();
  if (!signal.ok()) return fail(signal.status());
  auto server = poise::ikrpc::IkServer::create(cfg);
  if (!server.ok()) return fail(server.status());
  if (poise::Status st = (*server)->start(); !st.ok()) return fail(st);
  const auto served = (*server)->current();
  std::fprintf(stderr, "[poise-ik-server] robot %s, policy %s (version %llu), %s%s\n", served->solver->model().name.c_str(),
               served->policy.present ? served->policy.source.c_str() : "none (refinement only)",
               static_cast<unsigned long long>(served->policy.meta.version), cfg.tls_cert_file.empty() ? "plaintext" : "TLS",
               cfg.token.empty() ? "" : ", bearer token required");
  std::printf("listening on %s\n", withPort(cfg.listen, (*server)->port()).c_str());
  std::fflush(stdout);
  while (!(*signal)->wait(std::chrono::milliseconds(1000))) {
  }
  std::fprintf(stderr, "[poise-ik-server] signal %d: shutting down\n", (*signal)->signalNumber());
  (*server)->shutdown(std::chrono::milliseconds(2000));
  std::fprintf(stderr, "[poise-ik-server] stopped\n");
  return 0;
}
