// `poise view`: the web view of a robot and its IK answers (deploy/view_server.h, docs/view.md).
//   poise view --server HOST:PORT [--robot CFG] [--listen 127.0.0.1:8090] [--token T] [--tls-ca FILE]
//              [--web DIR] [--vendor DIR] [--timeout-ms 10000]
// Prints "view: http://HOST:PORT/" on stdout once it serves, then serves until SIGINT or SIGTERM.
// Exit codes: 0 stopped by a signal, 2 bad input (a flag, or a robot the server does not serve),
// 1 the IK server did not answer or the address could not be bound.
#include <chrono>
#include <cstdio>
#include <string>

#include "common/cli_flags.h"
#include "common/shutdown_signal.h"
#include "deploy/view_server.h"

#ifndef POISE_VIEW_DIR_DEFAULT
#define POISE_VIEW_DIR_DEFAULT "deploy/view"
#endif

namespace poise::cli {

int viewCommand(int argc, char** argv) {
  Flags flags({"--server", "--robot", "--listen", "--token", "--tls-ca", "--tls-server-name", "--web", "--vendor", "--timeout-ms"}, {}, {});
  if (Status st = flags.parse(argc, argv, 2); !st.ok()) return fail("view", st);
  if (!flags.positional().empty()) return fail("view", invalidArgument("unexpected argument '" + flags.positional().front() + "'"));
  if (!flags.has("--server")) return fail("view", invalidArgument("--server: missing HOST:PORT of a poise-ik-server"));

  view::ViewOptions options;
  const std::string listen = flags.get("--listen", "127.0.0.1:8090");
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0) return fail("view", invalidArgument("--listen: expected HOST:PORT, got '" + listen + "'"));
  options.host = listen.substr(0, colon);
  auto port = parseFinite("--listen port", listen.substr(colon + 1));
  if (!port.ok() || *port != static_cast<int>(*port)) return fail("view", invalidArgument("--listen: port '" + listen.substr(colon + 1) + "' is not an integer"));
  options.port = static_cast<int>(*port);
  const std::string view_dir = POISE_VIEW_DIR_DEFAULT;
  options.web_root = flags.get("--web", view_dir);
  options.vendor_root = flags.get("--vendor", view_dir + "/node_modules");
  auto timeout_ms = flags.getInt("--timeout-ms", 10000);
  if (!timeout_ms.ok()) return fail("view", timeout_ms.status());
  if (*timeout_ms < 1) return fail("view", invalidArgument("--timeout-ms: must be >= 1"));
  options.rpc_timeout = std::chrono::milliseconds(*timeout_ms);

  auto model = loadRobotModel(flags.get("--robot", defaultRobotConfigPath()));
  if (!model.ok()) return fail("view", model.status().withContext("--robot"));
  const ikrpc::IkClientOptions client_options = ikrpc::clientOptionsFromFlags(flags);
  auto client = ikrpc::IkClient::connect(client_options);
  if (!client.ok()) return fail("view", client.status());

  auto signal = ShutdownSignal::create();
  if (!signal.ok()) return fail("view", signal.status());
  auto server = view::ViewServer::start(*model, std::shared_ptr<const ikrpc::IkClient>(std::move(*client)), options);
  if (!server.ok()) return fail("view", server.status());
  std::printf("view: http://%s:%d/ (robot %s, IK server %s)\n", options.host.c_str(), (*server)->port(), (*model)->name.c_str(),
              client_options.target.c_str());
  std::fflush(stdout);
  while (!(*signal)->wait(std::chrono::milliseconds(1000))) {
  }
  (*server)->stop();
  return kExitOk;
}

}  // namespace poise::cli
