#include "deploy/view_server.h"

#include <exception>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <tuple>

#include "common/atomic_file.h"
#include "common/environment.h"
#include "deploy/guarded_http_server.h"
#include "deploy/view_files.h"
#include "deploy/view_json.h"

namespace poise::view {
namespace {

namespace fs = std::filesystem;
namespace v1 = poise::ik::v1;
using json = nlohmann::json;

void sendError(httplib::Response& res, int http_status, const std::string& message) {
  res.status = http_status;
  res.set_content(json{{"error", message}}.dump(), "application/json");
}

// grpc status -> (HTTP status, message): the server's INVALID_ARGUMENT is the caller's mistake.
void sendGrpcError(httplib::Response& res, const grpc::Status& st) {
  const bool bad_input = st.error_code() == grpc::StatusCode::INVALID_ARGUMENT;
  sendError(res, bad_input ? 400 : 502,
            bad_input ? st.error_message() : std::string("ik server: ") + ikrpc::grpcCodeName(st.error_code()) + ": " + st.error_message());
}

}  // namespace

Result<std::unique_ptr<ViewServer>> ViewServer::start(RobotModelPtr model, std::shared_ptr<const ikrpc::IkClient> client,
                                                      const ViewOptions& options) {
  if (options.port < 0 || options.port > 65535) return invalidArgument("--listen: port " + std::to_string(options.port) + " is not in [0, 65535]");
  for (const auto& [flag, dir, probe] : {std::tuple{"--web", options.web_root, "index.html"},
                                         std::tuple{"--vendor", options.vendor_root, "three/build/three.module.js"}}) {
    if (!fs::exists(fs::path(dir) / probe))
      return notFound(std::string(flag) + ": " + dir + " has no " + probe +
                      (std::string(flag) == "--vendor" ? " (run scripts/setup.sh: it installs the page's npm packages)" : ""));
  }
  v1::GetModelInfoResponse info;
  const grpc::Status st = client->modelInfo(&info, options.rpc_timeout);
  if (!st.ok())
    return Status(StatusCode::kUnavailable, std::string("--server: GetModelInfo failed: ") + ikrpc::grpcCodeName(st.error_code()) +
                                                ": " + st.error_message());
  if (info.robot_fingerprint() != model->fingerprint)
    return invalidArgument("--robot: " + model->config_path + " is robot '" + model->name + "' (" + fingerprintHex(model->fingerprint) +
                           ") but the server serves '" + info.robot_name() + "' (" + fingerprintHex(info.robot_fingerprint()) + ")");

  std::unique_ptr<ViewServer> self(new ViewServer());
  self->model_ = std::move(model);
  self->client_ = std::move(client);
  self->options_ = options;
  auto urdf = readWholeFile(self->model_->urdf_path);
  if (!urdf.ok()) return urdf.status().withContext("urdf");
  self->urdf_text_ = std::move(*urdf);
  self->meshes_ = std::make_unique<const MeshFiles>(self->urdf_text_, fs::path(self->model_->urdf_path).parent_path().string());

  ConnectionLimits limits;
  limits.max_connections = options.max_connections;
  limits.max_per_client = options.max_connections_per_client;
  limits.request_timeout = options.request_timeout;
  limits.idle_timeout = options.idle_timeout;
  limits.response_timeout = options.response_timeout;
  if (limits.max_connections < 1 || limits.max_per_client < 1 || limits.request_timeout.count() < 1 || limits.idle_timeout.count() < 1 ||
      limits.response_timeout.count() < 1)
    return invalidArgument("view: connection limits and timeouts must be >= 1 (max_connections " + std::to_string(limits.max_connections) +
                           ", per client " + std::to_string(limits.max_per_client) + ")");
  self->http_ = std::make_unique<GuardedHttpServer>(limits);
  GuardedHttpServer& http = *self->http_;
  http.set_payload_max_length(64 * 1024);  // a query is ~100 bytes: a larger body is refused (413), never buffered
  // Every error answer is JSON naming what went wrong; an exception in a handler is a 500 saying so.
  http.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    if (res.status == 413) return sendError(res, 413, "request: body over 64 KiB (a query is ~100 bytes)");
    sendError(res, res.status, "HTTP " + std::to_string(res.status) + ": " + req.method + " " + req.path);
  });
  http.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
    std::string what = "unknown exception";
    try {
      if (ep) std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    sendError(res, 500, "internal: " + req.method + " " + req.path + ": " + what);
  });
  http.set_file_extension_and_mimetype_mapping("js", "text/javascript");
  if (!http.set_mount_point("/vendor", options.vendor_root)) return notFound("--vendor: " + options.vendor_root + ": not a folder");
  if (!http.set_mount_point("/", options.web_root)) return notFound("--web: " + options.web_root + ": not a folder");

  ViewServer* s = self.get();
  http.Get("/api/model", [s](const httplib::Request&, httplib::Response& res) {
    v1::GetModelInfoResponse served;
    const grpc::Status st = s->client_->modelInfo(&served, s->options_.rpc_timeout);
    if (!st.ok()) return sendGrpcError(res, st);
    json out = modelJson(*s->model_, served);
    out["mesh_files"] = s->meshes_->listing();
    res.set_content(out.dump(), "application/json");
  });
  http.Post("/api/solve", [s](const httplib::Request& req, httplib::Response& res) {
    const json body = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
    if (body.is_discarded()) return sendError(res, 400, "request: body is not JSON (" + std::to_string(req.body.size()) + " bytes)");
    auto request = solveRequestFromJson(body);
    if (!request.ok()) return sendError(res, 400, request.status().message());
    const std::string route = body.value("route", std::string("service"));  // a string: checked above
    if (route == "policy") {
      // The policy's stage alone on a server without a policy for the hand would answer
      // NOT_REACHED in 0 steps with no reason: say why instead.
      v1::GetModelInfoResponse served;
      const grpc::Status st = s->client_->modelInfo(&served, s->options_.rpc_timeout);
      if (!st.ok()) return sendGrpcError(res, st);
      if (Status served_st = checkRouteServed(route, request->hand(), served); !served_st.ok()) return sendError(res, 400, served_st.message());
    }
    v1::SolveResponse answer;
    const grpc::Status st = s->client_->solve(*request, &answer, s->options_.rpc_timeout);
    if (!st.ok()) return sendGrpcError(res, st);
    auto out = answerJson(*s->model_, answer);
    if (!out.ok()) return sendError(res, 502, out.status().message());
    (*out)["route"] = route;
    (*out)["goal"] = body["goal"];
    (*out)["hand"] = body["hand"];
    res.set_content(out->dump(), "application/json");
  });
  // A reachable goal: the hand position of a random statically stable, collision-free posture
  // (as training samples its goals), from a seed, so a goal can be asked for again.
  http.Get("/api/goal", [s](const httplib::Request& req, httplib::Response& res) {
    EnvConfig env;
    env.hand = req.has_param("hand") ? req.get_param_value("hand") : s->model_->end_effectors.front().name;
    if (s->model_->findEndEffector(env.hand) < 0) return sendError(res, 400, "hand: '" + env.hand + "' is not a hand of robot '" + s->model_->name + "'");
    auto seed = seedFromQuery(req.has_param("seed") ? req.get_param_value("seed") : "1");
    if (!seed.ok()) return sendError(res, 400, seed.status().message());
    env.seed = *seed;
    auto reach = ReachEnv::create(s->model_, env);
    if (!reach.ok()) return sendError(res, 400, reach.status().message());
    Eigen::VectorXd q_goal;
    if (Status st = reach->sampleRestingConfiguration(&q_goal); !st.ok()) return sendError(res, 502, st.message());
    KinematicsData data(*s->model_);
    forwardKinematics(*s->model_, data, s->model_->fullConfiguration(q_goal));
    const Eigen::Vector3d p_W_goal = endEffectorPosition(*s->model_, data, s->model_->findEndEffector(env.hand));
    res.set_content(json{{"hand", env.hand}, {"seed", *seed}, {"goal", {p_W_goal.x(), p_W_goal.y(), p_W_goal.z()}}}.dump(), "application/json");
  });
  http.Get("/robot/urdf", [s](const httplib::Request&, httplib::Response& res) { res.set_content(s->urdf_text_, "application/xml"); });
  // The mesh files the URDF names, under its folder only (deploy/view_files.h): the page asks for
  // package://PKG/PATH as /robot/mesh/PKG/PATH (most robots ship without meshes: 404).
  http.Get(R"(/robot/mesh/(.*))", [s](const httplib::Request& req, httplib::Response& res) {
    const std::string rel = req.matches[1];
    auto file = s->meshes_->find(rel);
    if (!file.ok()) return sendError(res, file.status().code() == StatusCode::kInvalidArgument ? 400 : 404, file.status().message());
    auto bytes = readWholeFile(*file);
    if (!bytes.ok()) return sendError(res, 404, "mesh " + rel + ": " + bytes.status().message());
    res.set_content(*bytes, "application/octet-stream");
  });

  self->port_ = http.bindAndListen(options.host, options.port);
  if (self->port_ <= 0)
    return Status(StatusCode::kUnavailable, "--listen: cannot bind " + options.host + ":" + std::to_string(options.port) +
                                                (options.port == 0 ? " (any port)" : ""));
  self->thread_ = std::thread([s] { s->http_->listen_after_bind(); });
  return self;
}

void ViewServer::stop() {
  if (http_) http_->stopAll();
  if (thread_.joinable()) thread_.join();
}

ViewServer::~ViewServer() { stop(); }

}  // namespace poise::view
