#include "deploy/view_server.h"

#include <httplib.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <tuple>

#include "common/atomic_file.h"
#include "common/environment.h"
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

// A mesh the page asks for as /robot/mesh/PKG/PATH (package://PKG/PATH in the URDF): PATH, then
// PKG/PATH, under the URDF's folder. Empty when neither is a file (most robots ship without meshes).
std::string resolveMesh(const std::string& urdf_dir, const std::string& rel) {
  if (rel.find("..") != std::string::npos) return "";
  const size_t slash = rel.find('/');
  for (const std::string& cand : {slash == std::string::npos ? rel : rel.substr(slash + 1), rel}) {
    const fs::path p = fs::path(urdf_dir) / cand;
    if (fs::is_regular_file(p)) return p.string();
  }
  return "";
}

// Every <mesh filename="..."> of the URDF, as the page asks for it (package:// replaced by
// /robot/mesh/), and whether this server has the file.
json meshFiles(const std::string& urdf_text, const std::string& urdf_dir) {
  json out = json::object();
  const std::regex mesh_re(R"re(<mesh\s[^>]*filename\s*=\s*"([^"]+)")re");
  for (std::sregex_iterator it(urdf_text.begin(), urdf_text.end(), mesh_re), end; it != end; ++it) {
    std::string name = (*it)[1];
    const std::string prefix = "package://";
    const std::string rel = name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
    out["/robot/mesh/" + rel] = !resolveMesh(urdf_dir, rel).empty();
  }
  return out;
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
  self->urdf_dir_ = fs::path(self->model_->urdf_path).parent_path().string();

  self->http_ = std::make_unique<httplib::Server>();
  httplib::Server& http = *self->http_;
  http.set_read_timeout(5, 0);
  http.set_write_timeout(5, 0);
  http.set_payload_max_length(64 * 1024);  // a query is ~100 bytes: a larger body is refused (413), never buffered
  http.set_file_extension_and_mimetype_mapping("js", "text/javascript");
  if (!http.set_mount_point("/vendor", options.vendor_root)) return notFound("--vendor: " + options.vendor_root + ": not a folder");
  if (!http.set_mount_point("/", options.web_root)) return notFound("--web: " + options.web_root + ": not a folder");

  ViewServer* s = self.get();
  http.Get("/api/model", [s](const httplib::Request&, httplib::Response& res) {
    v1::GetModelInfoResponse served;
    const grpc::Status st = s->client_->modelInfo(&served, s->options_.rpc_timeout);
    if (!st.ok()) return sendGrpcError(res, st);
    json out = modelJson(*s->model_, served);
    out["mesh_files"] = meshFiles(s->urdf_text_, s->urdf_dir_);
    res.set_content(out.dump(), "application/json");
  });
  http.Post("/api/solve", [s](const httplib::Request& req, httplib::Response& res) {
    const json body = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
    if (body.is_discarded()) return sendError(res, 400, "request: body is not JSON (" + std::to_string(req.body.size()) + " bytes)");
    auto request = solveRequestFromJson(body);
    if (!request.ok()) return sendError(res, 400, request.status().message());
    v1::SolveResponse answer;
    const grpc::Status st = s->client_->solve(*request, &answer, s->options_.rpc_timeout);
    if (!st.ok()) return sendGrpcError(res, st);
    auto out = answerJson(*s->model_, answer);
    if (!out.ok()) return sendError(res, 502, out.status().message());
    (*out)["route"] = body.value("route", std::string("service"));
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
    const std::string seed_text = req.has_param("seed") ? req.get_param_value("seed") : "1";
    char* end = nullptr;
    const unsigned long long seed = std::strtoull(seed_text.c_str(), &end, 10);
    if (seed_text.empty() || *end != '\0') return sendError(res, 400, "seed: '" + seed_text + "' is not a non-negative integer");
    env.seed = seed;
    auto reach = ReachEnv::create(s->model_, env);
    if (!reach.ok()) return sendError(res, 400, reach.status().message());
    Eigen::VectorXd q_goal;
    if (Status st = reach->sampleRestingConfiguration(&q_goal); !st.ok()) return sendError(res, 502, st.message());
    KinematicsData data(*s->model_);
    forwardKinematics(*s->model_, data, s->model_->fullConfiguration(q_goal));
    const Eigen::Vector3d p_W_goal = endEffectorPosition(*s->model_, data, s->model_->findEndEffector(env.hand));
    res.set_content(json{{"hand", env.hand}, {"seed", seed}, {"goal", {p_W_goal.x(), p_W_goal.y(), p_W_goal.z()}}}.dump(), "application/json");
  });
  http.Get("/robot/urdf", [s](const httplib::Request&, httplib::Response& res) { res.set_content(s->urdf_text_, "application/xml"); });
  // Mesh files beside the URDF: the page asks for package://PKG/PATH as /robot/mesh/PKG/PATH and
  // this tries PATH and PKG/PATH under the URDF's folder (most robots ship without meshes: 404).
  http.Get(R"(/robot/mesh/(.+))", [s](const httplib::Request& req, httplib::Response& res) {
    const std::string rel = req.matches[1];
    if (rel.find("..") != std::string::npos) return sendError(res, 400, "mesh path: '..' is not allowed");
    const std::string file = resolveMesh(s->urdf_dir_, rel);
    auto bytes = file.empty() ? Result<std::string>(notFound("")) : readWholeFile(file);
    if (!bytes.ok()) return sendError(res, 404, "mesh " + rel + ": not beside the URDF (" + s->urdf_dir_ + ")");
    res.set_content(*bytes, "application/octet-stream");
  });

  if (options.port == 0) {
    self->port_ = http.bind_to_any_port(options.host);
    if (self->port_ <= 0) return Status(StatusCode::kUnavailable, "--listen: cannot bind " + options.host + " on any port");
  } else {
    if (!http.bind_to_port(options.host, options.port))
      return Status(StatusCode::kUnavailable, "--listen: cannot bind " + options.host + ":" + std::to_string(options.port));
    self->port_ = options.port;
  }
  self->thread_ = std::thread([s] { s->http_->listen_after_bind(); });
  return self;
}

void ViewServer::stop() {
  if (http_) http_->stop();
  if (thread_.joinable()) thread_.join();
}

ViewServer::~ViewServer() { stop(); }

}  // namespace poise::view
