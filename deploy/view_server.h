// ViewServer: the web view of a robot and its IK answers (`poise view`, docs/view.md). An HTTP
// server (cpp-httplib) that serves the page (deploy/view/), the front-end packages it imports
// (three.js and urdf-loader, installed by scripts/setup.sh under deploy/view/node_modules, served
// locally: no CDN), the robot's URDF, and a JSON API over a running poise-ik-server:
//   GET  /api/model   the robot as the page draws it (deploy/view_json.h modelJson), and which of
//                     the URDF's mesh files this server has (mesh_files)
//   POST /api/solve   {hand, goal: [x, y, z], tolerance?, route?}: the server's answer with, per
//                     step, the joints, hand, ZMP, margin and clearance (view_json.h answerJson)
//   GET  /api/goal?hand=H&seed=N   a reachable goal: the hand of a random stable posture
//   GET  /robot/urdf  the URDF text; GET /robot/mesh/<path> the mesh files it names, when present
//
// Contract:
// - Binds `host` (127.0.0.1 by default); port 0 picks a free one (port() tells which).
// - start() checks that the IK server answers GetModelInfo and serves the same robot (fingerprint),
//   else fails naming --robot or --server; no page is served for a robot the server does not solve.
// - Every gRPC call carries a deadline (options.rpc_timeout). Bad requests get HTTP 400 and
//   {"error": "..."} naming the field; the server's INVALID_ARGUMENT is passed on as 400 with its
//   message; other gRPC failures are 502 with the status code's name; a body over 64 KiB is 413;
//   every error body is {"error": ...}. The process keeps serving.
// - Files: the page (web_root) and its packages (vendor_root) by httplib's mounts, which refuse
//   paths climbing out; under /robot/mesh/ only the mesh files the URDF names, whose canonical
//   path lies under the URDF's folder (deploy/view_files.h): absolute paths, empty, "." and ".."
//   segments are 400, anything else not there (a symlink out of the folder too) 404.
// - Slow clients: connections per client address and in total, one deadline per request, per
//   idle wait and per response (ViewOptions; deploy/guarded_http_server.h).
// - Thread-safe: httplib runs handlers on its pool; the model is immutable and the client shared.
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "common/robot_model.h"
#include "common/status.h"
#include "deploy/ik_client.h"

namespace poise::view {

class GuardedHttpServer;
class MeshFiles;

struct ViewOptions {
  std::string host = "127.0.0.1";
  int port = 8090;
  std::string web_root;     // index.html, view.js
  std::string vendor_root;  // node_modules holding three/ and urdf-loader/
  std::chrono::milliseconds rpc_timeout{10000};
  // Slow clients (docs/view.md "Limits"): every open connection holds a thread of the server, so
  // these bound what slow, idle or many clients can hold. Over a limit, a new connection is
  // answered 503 and closed before any of its bytes is read.
  int max_connections = 64;             // open at once, all clients together
  int max_connections_per_client = 16;  // open at once from one client IP address (a browser opens 6)
  // A request's line, headers and body must all arrive within this time of its first byte: one
  // deadline for the whole request, not renewed by each byte (a trickling client is cut, 408).
  std::chrono::milliseconds request_timeout{10000};
  std::chrono::milliseconds idle_timeout{5000};       // for the next request on a kept-alive connection
  std::chrono::milliseconds response_timeout{60000};  // for writing one whole response
};

class ViewServer {
 public:
  static Result<std::unique_ptr<ViewServer>> start(RobotModelPtr model, std::shared_ptr<const ikrpc::IkClient> client,
                                                   const ViewOptions& options);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  int port() const { return port_; }
  // Stops listening and joins the server thread.
  void stop();

 private:
  ViewServer() = default;
  RobotModelPtr model_;
  std::shared_ptr<const ikrpc::IkClient> client_;
  ViewOptions options_;
  std::string urdf_text_;
  std::unique_ptr<const MeshFiles> meshes_;
  std::unique_ptr<GuardedHttpServer> http_;
  std::thread thread_;
  int port_ = 0;
};

}  // namespace poise::view
