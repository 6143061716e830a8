// Policy: an exported actor network (a feed-forward sequence of layers) and its forward pass with
// Eigen and hand-vectorised kernels, activations in double. No LibTorch: this is what the
// deployed solver links.
//
// Contract:
// - A Policy is immutable after fromLayers()/loadPolicy(); share it read-only between threads
//   (e.g. std::shared_ptr<const Policy>). act(state, action, ws) is const and thread-safe as long
//   as each thread owns its Workspace; after the first call with a given workspace it allocates
//   nothing. act(state) and actBatch() allocate their results and are thread-safe.
// - fromLayers() validates the layer parameters and the shape chain state_size -> ... ->
//   action_size; invalid input is a Status naming the layer index and field, never an abort.
// - Layer semantics follow PyTorch: Linear is y = W x + b with W stored out x in; BatchNorm is
//   BatchNorm1d in eval mode with running statistics; CReLU is cat(relu(x), relu(-x)).
// - act() and actBatch() agree bit for bit: the batch runs the same per-sample kernels. Results
//   match a LibTorch float64 forward to rounding (summation order differs), not bit for bit.
// - A Linear layer whose weights are all float32 values (every export of a LibTorch float32
//   network) runs on float32 copies of them with the widest vector unit the CPU has, picked once
//   per process: AVX2 + FMA widens each weight to double (exact); AVX-512 sums the products of
//   four columns in float32 before adding them to the double accumulator (~1e-7 relative, far
//   inside float32 training's own rounding); other CPUs use the SSE2 double kernel. Results may
//   therefore differ in the last bits between machines, never between calls on one machine.
// - Non-finite states give unspecified (typically NaN) actions; callers validate their inputs.
// - A residual policy (meta.residual == "dls") acts clip(dlsBaseAction(state) + k * network(state),
//   +-action_bound) (+-dlsRampCap(state) with meta.residual_clip_to_ramp; k = 1, or
//   dlsRampCap(state) / (speed * action_bound) with meta.residual_correction_ramped): the network learns a correction to the classical step of
//   actor/dls_baseline.h, computed from the state, so an untrained residual policy already acts as
//   that controller (dls-guarded: the hand step, the CoM step and the collision damper). It needs
//   the guarded layout (state_size = 13 * action_size + 18).
//
// File format, version 4 (version 3 is the same without the residual flags, version 2 also
// without residual_limit_gain, version 1 without any residual field; a policy is written in the
// oldest version that holds it: no residual 1, a residual with limit gain 0 and no flag version
// 2, no flag 3, otherwise 4; all four are read) (all integers and floats little-endian; float64 is IEEE-754 binary64):
//   offset 0   u8[8]   magic "POISEPOL"
//              u32     format version (= kPolicyFormatVersion)
//              u64     meta.robot_fingerprint
//              u64     meta.version
//              i32     meta.state_size
//              i32     meta.action_size
//              f64     meta.action_bound
//              str     meta.state_layout, meta.hand, meta.preset, meta.notes
//                      (each: u32 byte length, then that many UTF-8 bytes, no terminator)
//              str     meta.residual                       (version 2 and later)
//              f64     meta.residual_speed, meta.residual_ramp_steps   (version 2 and later)
//              f64     meta.residual_limit_gain            (version 3 and later)
//              u32     residual flags, not 0: bit 0 meta.residual_ramp_on_sum, bit 1
//                      meta.residual_clip_to_ramp, bit 2 meta.residual_correction_ramped, no
//                      other bit  (version 4; older files: none)
//              u32     layer count
//              per layer: u32 kind (LayerKind), u32 rows, u32 cols, then its arrays as f64:
//                kLinear     rows = out, cols = in: weight (rows*cols, ROW-major, i.e. the
//                            layout of a contiguous torch weight), then bias (rows)
//                kBatchNorm  rows = width, cols = 1: mean, var, gamma, beta (rows each), then eps
//                kScale      rows = width, cols = 1: scale (rows)
//                kReLU, kCReLU, kTanh  rows = cols = 0: no arrays (widths follow from the chain)
//              u64     FNV-1a 64-bit checksum (offset basis 0xcbf29ce484222325, prime
//                      0x100000001b3) of every byte before it
// A reader rejects other magic, any other format version, a short file, a checksum mismatch,
// trailing bytes and anything fromLayers() rejects. Bump the version for any layout change.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "actor/dls_baseline.h"
#include "common/status.h"

namespace poise {

inline constexpr uint32_t kPolicyFormatVersion = 4;  // the newest version read and written

// The numbers are the on-disk kind tags: never renumber, only append.
enum class LayerKind : uint32_t { kLinear = 1, kBatchNorm = 2, kReLU = 3, kCReLU = 4, kTanh = 5, kScale = 6, kLayerNorm = 7, kClamp = 8 };

// "kLinear", ... for messages; "unknown" for values outside the enum.
const char* layerKindName(LayerKind kind);

struct Layer {
  LayerKind kind = LayerKind::kLinear;
  Eigen::MatrixXd weight;  // kLinear: out x in
  Eigen::VectorXd bias;    // kLinear: out
  // kBatchNorm (inference form, PyTorch BatchNorm1d semantics):
  // y = (x - mean) / sqrt(var + eps) * gamma + beta
  Eigen::VectorXd mean, var, gamma, beta;
  double eps = 1e-5;
  // kCReLU: y = [relu(x), relu(-x)] (doubles the width). kScale: y = x .* scale (per output; e.g.
  // the action bound).
  Eigen::VectorXd scale;
  // kLayerNorm (PyTorch LayerNorm over the features): y = (x - mean(x)) / sqrt(var(x) + eps) *
  // gamma + beta, with gamma, beta and eps above. kClamp: y = clamp(x, -clip, clip) (e.g. a
  // normalised state clipped to +-5 sigma).
  double clip = 0.0;

  static Layer linear(Eigen::MatrixXd weight, Eigen::VectorXd bias);
  static Layer batchNorm(Eigen::VectorXd mean, Eigen::VectorXd var, Eigen::VectorXd gamma, Eigen::VectorXd beta,
                         double eps = 1e-5);
  static Layer relu();
  static Layer crelu();
  static Layer tanh();
  static Layer scaleBy(Eigen::VectorXd scale);
  static Layer layerNorm(Eigen::VectorXd gamma, Eigen::VectorXd beta, double eps = 1e-5);
  static Layer clampTo(double clip);
};

struct PolicyMeta {
  uint64_t robot_fingerprint = 0;  // RobotModel::fingerprint of the robot it was trained on
  uint64_t version = 0;            // policy version (learner update count or weights version)
  int state_size = 0, action_size = 0;
  double action_bound = 0.0;       // rad per step
  std::string state_layout;        // "paper", "extended" or "guarded" (common/environment.h)
  std::string hand;                // end effector name, e.g. "right"
  std::string preset;              // "paper" / "fast" ...
  std::string notes;               // free text: the robot's name, training steps, date, command
  // "" (the network is the action) or "dls" (the network adds to the baseline's action, with the
  // baseline's speed, ramp and joint-limit avoidance gain; actor/dls_baseline.h).
  std::string residual;
  double residual_speed = 0.0, residual_ramp_steps = 0.0, residual_limit_gain = 0.0;
  bool residual_ramp_on_sum = false;  // the base's ramp caps the summed step (DlsBaselineConfig::ramp_on_sum)
  // The summed action base + network is clipped to the base's ramped cap (dlsRampCap) instead of
  // the action bound, so the correction cannot jump from rest faster than the base's ramp allows.
  bool residual_clip_to_ramp = false;
  // The network's correction is scaled by dlsRampCap / (speed * action_bound): a fraction of the
  // base's current cap, not of the bound, so where the base moves slowly the correction is small
  // too and cannot hold the ramp's cap down by cancelling the base's step.
  bool residual_correction_ramped = false;
};

// The classical controller a policy is measured against: a residual policy's own base (its
// metadata's speed, ramp, limit gain and ramp placement), else the shipped yardstick.
DlsBaselineConfig policyBaseConfig(const PolicyMeta& meta);

class Policy {
 public:
  // Validates meta (positive sizes, finite non-negative action_bound), every layer's parameters
  // (sizes, finite values, var >= 0, eps >= 0 with var + eps > 0), the residual fields (a known
  // name, the guarded layout's state size, speed in (0, 1], ramp >= 0) and the shape chain from
  // state_size to action_size. Messages name the layer index and field, e.g.
  // "layer 3 (kLinear): weight has 800 columns but its input is 600 wide".
  static Result<Policy> fromLayers(PolicyMeta meta, std::vector<Layer> layers);

  // Per-thread scratch, sized to the widest layer on first use: two ping-pong activation vectors
  // and the non-zero input indices of the Linear layers fed by ReLU/CReLU.
  struct Workspace {
    Eigen::VectorXd a, b;
    Eigen::VectorXi nz;
  };
  // Forward pass for one state. state.size() must be state_size and action.size() action_size
  // (programming errors: checked by POISE_DEMAND).
  void act(const Eigen::Ref<const Eigen::VectorXd>& state, Eigen::Ref<Eigen::VectorXd> action, Workspace& ws) const;
  Eigen::VectorXd act(const Eigen::VectorXd& state) const;  // convenience; allocates
  // Batch forward: states is batch x state_size (a row per sample); returns batch x action_size.
  Eigen::MatrixXd actBatch(const Eigen::MatrixXd& states) const;

  const PolicyMeta& meta() const { return meta_; }
  const std::vector<Layer>& layers() const { return layers_; }
  int stateSize() const { return meta_.state_size; }
  int actionSize() const { return meta_.action_size; }
  int maxWidth() const { return max_width_; }  // widest activation, the workspace size

 private:
  // A layer prepared for the forward pass; parameters stay in layers_ (kept for saving).
  struct Step {
    LayerKind kind = LayerKind::kLinear;
    int in = 0, out = 0;
    bool sparse_input = false;     // kLinear fed by ReLU/CReLU: skip the zero inputs
    Eigen::VectorXd mul, add;      // kBatchNorm folded to y = x .* mul + add
    Eigen::MatrixXf weight_f;      // kLinear: the weights as float32 when that is exact (else empty)
  };
  Policy() = default;
  void forward(const double* state, double* action, double* a, double* b, int* nz) const;

  PolicyMeta meta_;
  std::vector<Layer> layers_;
  std::vector<Step> steps_;
  int max_width_ = 0;
};

// Writes p in the format above, atomically: writes `path.tmp`, fsyncs it, renames it over `path`
// and fsyncs the directory. On failure `path` is untouched and the temporary file is removed;
// the status is notFound when the directory does not exist, unavailable for other I/O errors.
Status savePolicy(const Policy& p, const std::string& path);

// Reads and validates a policy file (see the format above); every message starts with the path.
// notFound: no such file. invalidArgument: not a policy file (magic), an unsupported format
// version, or a meta/layer value fromLayers() rejects. dataLoss: truncated, checksum mismatch,
// malformed layer records, trailing bytes.
// expected_fingerprint (0 skips) and expected_state_size (-1 skips) guard against serving a policy
// trained for another robot or state layout: a mismatch is invalidArgument naming the field, e.g.
// "p.pol: robot_fingerprint 0x... does not match the robot 0x...". Thread-safe.
Result<Policy> loadPolicy(const std::string& path, uint64_t expected_fingerprint = 0, int expected_state_size = -1);

// The same format in memory (the weights message on the wire carries these bytes). `source` names
// the origin in error messages (a path, or e.g. "weights v42 from learner").
std::vector<uint8_t> encodePolicy(const Policy& p);
Result<Policy> decodePolicy(const std::vector<uint8_t>& bytes, const std::string& source, uint64_t expected_fingerprint = 0,
                            int expected_state_size = -1);

}  // namespace poise
