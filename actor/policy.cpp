#include "actor/policy.h"

#include "actor/dls_baseline.h"
#include "common/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <type_traits>
#include <utility>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#elif defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace poise {

DlsBaselineConfig policyBaseConfig(const PolicyMeta& meta) {
  if (meta.residual != "dls") return shippedYardstickConfig();
  return dlsBaseConfigFor("dls-guarded", meta.residual_speed, static_cast<int>(meta.residual_ramp_steps), meta.residual_limit_gain,
                          meta.residual_ramp_on_sum);
}

namespace {

constexpr uint32_t kRampOnSum = 1u, kClipToRamp = 2u, kCorrectionRamped = 4u;  // the version 4 residual flags
constexpr char kMagic[8] = {'P', 'O', 'I', 'S', 'E', 'P', 'O', 'L'};
constexpr size_t kHeaderSize = sizeof(kMagic) + 4;  // magic + format version
constexpr size_t kChecksumSize = 8;

std::string hex64(uint64_t v) {
  char buf[19];
  std::snprintf(buf, sizeof(buf), "0x%016llx", static_cast<unsigned long long>(v));
  return buf;
}

std::string layerName(size_t i, LayerKind kind) {
  return "layer " + std::to_string(i) + " (" + layerKindName(kind) + ")";
}

template <typename Derived>
bool allFinite(const Eigen::DenseBase<Derived>& m) {
  return m.derived().array().isFinite().all();
}

Status ioError(const std::string& path, const std::string& what, int err) {
  const std::string m = path + ": " + what + ": " + std::strerror(err);
  return err == ENOENT ? notFound(m) : Status(StatusCode::kUnavailable, m);
}

// ---- Forward kernels. Each reads `in` values at x and writes at y; x == y is allowed for the
// element-wise ones. Raw pointers keep the ping-pong buffers free of Eigen resizes.

void denseLinear(const Layer& l, const double* x, double* y) {
  Eigen::Map<const Eigen::VectorXd> xv(x, l.weight.cols());
  Eigen::Map<Eigen::VectorXd> yv(y, l.weight.rows());
  yv = l.bias;
  yv.noalias() += l.weight * xv;
}

// Input from ReLU/CReLU is about half zeros (CReLU: at least half), so summing only the columns of
// the non-zero inputs halves the flops and, more importantly, the weight bytes read: the paper
// actor's 2 MB of weights do not fit in L2, so its forward pass is bound by memory bandwidth
// (paper actor, -O2 SSE2 build on the dev VM: 30 us against 55 us with Eigen's dense gemv). Eigen's expression templates
// reload their operands each packet in this loop shape, so it is written with Eigen's packet
// primitives (SSE2/AVX/NEON as compiled, scalar where vectorisation is off).
// `x` is compacted in place (it is a workspace buffer, dead after this layer) and `nz` receives
// the columns. NaN != 0, so NaN inputs still propagate. Per row the sum is bias, then the
// non-zero columns in increasing order: deterministic, the same for act() and actBatch().
using Packet = Eigen::internal::packet_traits<double>::type;
constexpr int kP = Eigen::internal::packet_traits<double>::size;

inline Packet load(const double* p) { return Eigen::internal::ploadu<Packet>(p); }
inline Packet load(const float* p) {  // float32 weights widened: exact, so equal to the double kernel's sums
  double w[kP];
  for (int k = 0; k < kP; ++k) w[k] = p[k];
  return Eigen::internal::ploadu<Packet>(w);
}
template <typename W>
inline Packet madd(const W* w, const Packet& v, const Packet& acc) { return Eigen::internal::pmadd(load(w), v, acc); }

// y += W[:, nz[i]] * x[i] over the k compacted non-zero inputs; y holds the bias on entry.
// Four whole columns per pass: sequential streams the prefetcher follows, y stays in L1.
template <typename W>
void accumulateColumns(const W* Wt, Eigen::Index rows, const int* nz, const double* x, int k, double* y) {
  namespace ei = Eigen::internal;
  const Eigen::Index ld = rows;
  const Eigen::Index rv = rows - rows % kP;  // rows done with packets
  int i = 0;
  for (; i + 4 <= k; i += 4) {
    const W* c0 = Wt + nz[i] * ld;
    const W* c1 = Wt + nz[i + 1] * ld;
    const W* c2 = Wt + nz[i + 2] * ld;
    const W* c3 = Wt + nz[i + 3] * ld;
    const double s0 = x[i], s1 = x[i + 1], s2 = x[i + 2], s3 = x[i + 3];
    const Packet v0 = ei::pset1<Packet>(s0), v1 = ei::pset1<Packet>(s1), v2 = ei::pset1<Packet>(s2),
                 v3 = ei::pset1<Packet>(s3);
    for (Eigen::Index r = 0; r < rv; r += kP) {
      ei::pstoreu(y + r, madd(c3 + r, v3, madd(c2 + r, v2, madd(c1 + r, v1, madd(c0 + r, v0, load(y + r))))));
    }
    for (Eigen::Index r = rv; r < rows; ++r)
      y[r] = y[r] + double(c0[r]) * s0 + double(c1[r]) * s1 + double(c2[r]) * s2 + double(c3[r]) * s3;
  }
  for (; i < k; ++i) {
    const W* c = Wt + nz[i] * ld;
    const Packet v = ei::pset1<Packet>(x[i]);
    for (Eigen::Index r = 0; r < rv; r += kP) ei::pstoreu(y + r, madd(c + r, v, load(y + r)));
    for (Eigen::Index r = rv; r < rows; ++r) y[r] += double(c[r]) * x[i];
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
// The same loop on float32 weights with the wide vector units, compiled for them function by
// function and picked at run time (the build itself targets baseline x86-64, SSE2).
// GCC 12's own AVX-512 headers trip -Wmaybe-uninitialized (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
// AVX-512: four columns' products are summed in float32, 16 rows per instruction (the weights
// are float32 already; the activation is rounded to float32 for the product), and that partial
// sum is added to y in double. Half the instructions of converting every weight to double; the
// result stays within ~1e-7 relative of the all-double sum.
__attribute__((target("avx512f,avx2,fma"))) void accumulateAvx512(const float* Wt, Eigen::Index rows, const int* nz,
                                                                   const double* x, int k, double* y) {
  const Eigen::Index ld = rows;
  int i = 0;
  for (; i + 4 <= k; i += 4) {
    const float *c0 = Wt + nz[i] * ld, *c1 = Wt + nz[i + 1] * ld, *c2 = Wt + nz[i + 2] * ld, *c3 = Wt + nz[i + 3] * ld;
    const float f0 = static_cast<float>(x[i]), f1 = static_cast<float>(x[i + 1]), f2 = static_cast<float>(x[i + 2]),
                f3 = static_cast<float>(x[i + 3]);
    const __m512 v0 = _mm512_set1_ps(f0), v1 = _mm512_set1_ps(f1), v2 = _mm512_set1_ps(f2), v3 = _mm512_set1_ps(f3);
    Eigen::Index r = 0;
    for (; r + 16 <= rows; r += 16) {
      __m512 p = _mm512_mul_ps(_mm512_loadu_ps(c0 + r), v0);
      p = _mm512_fmadd_ps(_mm512_loadu_ps(c1 + r), v1, p);
      p = _mm512_fmadd_ps(_mm512_loadu_ps(c2 + r), v2, p);
      p = _mm512_fmadd_ps(_mm512_loadu_ps(c3 + r), v3, p);
      const __m512d lo = _mm512_cvtps_pd(_mm512_castps512_ps256(p));
      const __m512d hi = _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(p), 1)));
      _mm512_storeu_pd(y + r, _mm512_add_pd(_mm512_loadu_pd(y + r), lo));
      _mm512_storeu_pd(y + r + 8, _mm512_add_pd(_mm512_loadu_pd(y + r + 8), hi));
    }
    if (r + 8 <= rows) {
      const __m256 w0 = _mm256_set1_ps(f0), w1 = _mm256_set1_ps(f1), w2 = _mm256_set1_ps(f2), w3 = _mm256_set1_ps(f3);
      __m256 p = _mm256_mul_ps(_mm256_loadu_ps(c0 + r), w0);
      p = _mm256_fmadd_ps(_mm256_loadu_ps(c1 + r), w1, p);
      p = _mm256_fmadd_ps(_mm256_loadu_ps(c2 + r), w2, p);
      p = _mm256_fmadd_ps(_mm256_loadu_ps(c3 + r), w3, p);
      _mm512_storeu_pd(y + r, _mm512_add_pd(_mm512_loadu_pd(y + r), _mm512_cvtps_pd(p)));
      r += 8;
    }
    for (; r < rows; ++r) y[r] += static_cast<double>(c0[r] * f0 + c1[r] * f1 + c2[r] * f2 + c3[r] * f3);
  }
  for (; i < k; ++i) {
    const float* c = Wt + nz[i] * ld;
    const double s0 = x[i];
    for (Eigen::Index r = 0; r < rows; ++r) y[r] += double(c[r]) * s0;
  }
}
__attribute__((target("avx2,fma"))) inline __m256d widen4(const float* p) { return _mm256_cvtps_pd(_mm_loadu_ps(p)); }

// AVX2 + FMA: each float32 weight widened to double (exact), four columns per pass, sums in double.
__attribute__((target("avx2,fma"))) void accumulateAvx2(const float* Wt, Eigen::Index rows, const int* nz, const double* x,
                                                        int k, double* y) {
  const Eigen::Index ld = rows;
  int i = 0;
  for (; i + 4 <= k; i += 4) {
    const float *c0 = Wt + nz[i] * ld, *c1 = Wt + nz[i + 1] * ld, *c2 = Wt + nz[i + 2] * ld, *c3 = Wt + nz[i + 3] * ld;
    const double s0 = x[i], s1 = x[i + 1], s2 = x[i + 2], s3 = x[i + 3];
    const __m256d v0 = _mm256_set1_pd(s0), v1 = _mm256_set1_pd(s1), v2 = _mm256_set1_pd(s2), v3 = _mm256_set1_pd(s3);
    Eigen::Index r = 0;
    for (; r + 4 <= rows; r += 4) {
      __m256d acc = _mm256_fmadd_pd(widen4(c0 + r), v0, _mm256_loadu_pd(y + r));
      acc = _mm256_fmadd_pd(widen4(c1 + r), v1, acc);
      acc = _mm256_fmadd_pd(widen4(c2 + r), v2, acc);
      _mm256_storeu_pd(y + r, _mm256_fmadd_pd(widen4(c3 + r), v3, acc));
    }
    for (; r < rows; ++r) y[r] = y[r] + double(c0[r]) * s0 + double(c1[r]) * s1 + double(c2[r]) * s2 + double(c3[r]) * s3;
  }
  for (; i < k; ++i) {
    const float* c = Wt + nz[i] * ld;
    const __m256d v = _mm256_set1_pd(x[i]);
    Eigen::Index r = 0;
    for (; r + 4 <= rows; r += 4) _mm256_storeu_pd(y + r, _mm256_fmadd_pd(widen4(c + r), v, _mm256_loadu_pd(y + r)));
    for (; r < rows; ++r) y[r] += double(c[r]) * x[i];
  }
}
#pragma GCC diagnostic pop
#endif

using FloatKernel = void (*)(const float*, Eigen::Index, const int*, const double*, int, double*);

// Chosen once per process, so every forward pass of a process sums in the same order.
FloatKernel floatKernel() {
  static const FloatKernel kernel = [] {
#if defined(__x86_64__) && defined(__GNUC__)
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f")) return static_cast<FloatKernel>(&accumulateAvx512);
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return static_cast<FloatKernel>(&accumulateAvx2);
#endif
    return static_cast<FloatKernel>(&accumulateColumns<float>);
  }();
  return kernel;
}

// W: double, or float when every weight of the layer is a float32 value (a LibTorch float32
// network exported to this file always is): the paper actor's weights then take 1 MB, not 2, and
// the wide-vector kernels above apply.
template <typename W>
void sparseLinear(const W* weights, Eigen::Index rows, Eigen::Index cols, const double* bias, double* x, int* nz,
                  double* y) {
  int k = 0;
  for (int j = 0, n = static_cast<int>(cols); j < n; ++j) {  // branch-free compaction
    const double v = x[j];
    nz[k] = j;
    x[k] = v;
    k += v != 0.0;
  }
  std::copy_n(bias, rows, y);
  if constexpr (std::is_same_v<W, float>) floatKernel()(weights, rows, nz, x, k, y);
  else accumulateColumns(weights, rows, nz, x, k, y);
}

// Explicit loops for the activations: PyTorch propagates NaN through relu, and Eigen's
// vectorised max does not promise to.
inline double reluNaN(double v) { return v < 0.0 ? 0.0 : v; }  // NaN < 0 is false: NaN passes

// y[j] = reluNaN(sign * x[j]), branch-free: the signs of a layer's pre-activations are random, so
// a branch per entry mispredicts half the time (it was 45% of the paper actor's forward pass).
// SSE2's max returns its second operand when either is NaN, and for 0 vs -0, exactly reluNaN.
// y == x is allowed.
inline void reluInto(const double* x, double* y, int n, bool negate) {
#if defined(__SSE2__)
  const __m128d zero = _mm_setzero_pd(), sign = _mm_set1_pd(negate ? -0.0 : 0.0);
  int j = 0;
  for (; j + 2 <= n; j += 2) _mm_storeu_pd(y + j, _mm_max_pd(zero, _mm_xor_pd(_mm_loadu_pd(x + j), sign)));
  for (; j < n; ++j) y[j] = _mm_cvtsd_f64(_mm_max_sd(zero, _mm_xor_pd(_mm_set_sd(x[j]), sign)));
#else
  for (int j = 0; j < n; ++j) y[j] = reluNaN(negate ? -x[j] : x[j]);
#endif
}

}  // namespace

const char* layerKindName(LayerKind kind) {
  switch (kind) {
    case LayerKind::kLinear: return "kLinear";
    case LayerKind::kBatchNorm: return "kBatchNorm";
    case LayerKind::kReLU: return "kReLU";
    case LayerKind::kCReLU: return "kCReLU";
    case LayerKind::kTanh: return "kTanh";
    case LayerKind::kScale: return "kScale";
    case LayerKind::kLayerNorm: return "kLayerNorm";
    case LayerKind::kClamp: return "kClamp";
  }
  return "unknown";
}

Layer Layer::linear(Eigen::MatrixXd weight, Eigen::VectorXd bias) {
  Layer l;
  l.kind = LayerKind::kLinear;
  l.weight = std::move(weight);
  l.bias = std::move(bias);
  return l;
}

Layer Layer::batchNorm(Eigen::VectorXd mean, Eigen::VectorXd var, Eigen::VectorXd gamma, Eigen::VectorXd beta,
                       double eps) {
  Layer l;
  l.kind = LayerKind::kBatchNorm;
  l.mean = std::move(mean);
  l.var = std::move(var);
  l.gamma = std::move(gamma);
  l.beta = std::move(beta);
  l.eps = eps;
  return l;
}

Layer Layer::relu() {
  Layer l;
  l.kind = LayerKind::kReLU;
  return l;
}

Layer Layer::crelu() {
  Layer l;
  l.kind = LayerKind::kCReLU;
  return l;
}

Layer Layer::tanh() {
  Layer l;
  l.kind = LayerKind::kTanh;
  return l;
}

Layer Layer::scaleBy(Eigen::VectorXd scale) {
  Layer l;
  l.kind = LayerKind::kScale;
  l.scale = std::move(scale);
  return l;
}

Layer Layer::layerNorm(Eigen::VectorXd gamma, Eigen::VectorXd beta, double eps) {
  Layer l;
  l.kind = LayerKind::kLayerNorm;
  l.gamma = std::move(gamma);
  l.beta = std::move(beta);
  l.eps = eps;
  return l;
}

Layer Layer::clampTo(double clip) {
  Layer l;
  l.kind = LayerKind::kClamp;
  l.clip = clip;
  return l;
}

// ---------------------------------------------------------------------------------------------
// Construction and validation

Result<Policy> Policy::fromLayers(PolicyMeta meta, std::vector<Layer> layers) {
  if (meta.state_size <= 0) return invalidArgument("state_size must be positive, got " + std::to_string(meta.state_size));
  if (meta.action_size <= 0) {
    return invalidArgument("action_size must be positive, got " + std::to_string(meta.action_size));
  }
  if (!std::isfinite(meta.action_bound) || meta.action_bound < 0.0) {
    return invalidArgument("action_bound must be finite and non-negative, got " + std::to_string(meta.action_bound));
  }
  if (layers.empty()) return invalidArgument("a policy needs at least one layer");
  if (!meta.residual.empty()) {
    if (meta.residual != "dls") return invalidArgument("residual: expected \"\" or \"dls\", got '" + meta.residual + "'");
    if (!dlsBaseReadsLayout(meta.state_layout))
      return invalidArgument("residual: the dls base needs state_layout guarded, got '" + meta.state_layout + "'");
    const int layout_size = ReachEnv::stateSizeFor(meta.state_layout, meta.action_size);
    if (meta.state_size != layout_size)
      return invalidArgument("residual: the dls base needs the " + meta.state_layout + " layout's " + std::to_string(layout_size) +
                             " state values, got state_size " + std::to_string(meta.state_size));
    if (!(meta.residual_speed > 0.0 && meta.residual_speed <= 1.0))
      return invalidArgument("residual_speed: must be in (0, 1], got " + std::to_string(meta.residual_speed));
    if (!(meta.residual_ramp_steps >= 0.0 && meta.residual_ramp_steps <= 1e6 && std::floor(meta.residual_ramp_steps) == meta.residual_ramp_steps))
      return invalidArgument("residual_ramp_steps: must be a whole number in [0, 1e6], got " + std::to_string(meta.residual_ramp_steps));
    if (!(meta.residual_limit_gain >= 0.0 && meta.residual_limit_gain <= 2.0))
      return invalidArgument("residual_limit_gain: must be in [0, 2], got " + std::to_string(meta.residual_limit_gain));
  } else if (meta.residual_limit_gain != 0.0) {
    return invalidArgument("residual_limit_gain: must be 0 without a residual, got " + std::to_string(meta.residual_limit_gain));
  } else if (meta.residual_ramp_on_sum) {
    return invalidArgument("residual_ramp_on_sum: must be 0 without a residual");
  } else if (meta.residual_clip_to_ramp) {
    return invalidArgument("residual_clip_to_ramp: must be 0 without a residual");
  } else if (meta.residual_correction_ramped) {
    return invalidArgument("residual_correction_ramped: must be 0 without a residual");
  }

  Policy p;
  p.steps_.reserve(layers.size());
  int width = meta.state_size;
  int max_width = width;
  LayerKind prev = LayerKind::kLinear;
  for (size_t i = 0; i < layers.size(); ++i) {
    const Layer& l = layers[i];
    const std::string name = layerName(i, l.kind);
    const std::string in_desc = "its input is " + std::to_string(width) + " wide";
    auto vecCheck = [&](const Eigen::VectorXd& v, const char* field) -> Status {
      if (v.size() != width) {
        return invalidArgument(name + ": " + field + " has " + std::to_string(v.size()) + " entries but " + in_desc);
      }
      if (!allFinite(v)) return invalidArgument(name + ": " + field + " has a non-finite entry");
      return Status::Ok();
    };
    Step s{l.kind, width, width, false, {}, {}, {}};
    switch (l.kind) {
      case LayerKind::kLinear: {
        if (l.weight.cols() != width) {
          return invalidArgument(name + ": weight has " + std::to_string(l.weight.cols()) + " columns but " + in_desc);
        }
        if (l.weight.rows() <= 0) return invalidArgument(name + ": weight has no rows");
        if (l.weight.rows() > std::numeric_limits<int>::max() / 2) return invalidArgument(name + ": weight is too tall");
        if (l.bias.size() != l.weight.rows()) {
          return invalidArgument(name + ": bias has " + std::to_string(l.bias.size()) + " entries but weight has " +
                                 std::to_string(l.weight.rows()) + " rows");
        }
        if (!allFinite(l.weight)) return invalidArgument(name + ": weight has a non-finite entry");
        if (!allFinite(l.bias)) return invalidArgument(name + ": bias has a non-finite entry");
        s.out = static_cast<int>(l.weight.rows());
        s.sparse_input = i > 0 && (prev == LayerKind::kReLU || prev == LayerKind::kCReLU);
        if ((l.weight.cast<float>().cast<double>().array() == l.weight.array()).all())
          s.weight_f = l.weight.cast<float>();
        break;
      }
      case LayerKind::kBatchNorm: {
        POISE_RETURN_IF_ERROR(vecCheck(l.mean, "mean"));
        POISE_RETURN_IF_ERROR(vecCheck(l.var, "var"));
        POISE_RETURN_IF_ERROR(vecCheck(l.gamma, "gamma"));
        POISE_RETURN_IF_ERROR(vecCheck(l.beta, "beta"));
        if (!std::isfinite(l.eps) || l.eps < 0.0) {
          return invalidArgument(name + ": eps must be finite and non-negative, got " + std::to_string(l.eps));
        }
        if ((l.var.array() < 0.0).any()) return invalidArgument(name + ": var has a negative entry");
        if (((l.var.array() + l.eps) <= 0.0).any()) return invalidArgument(name + ": var + eps has a zero entry");
        // PyTorch's eval-mode kernel form: invstd first, then one multiply-add per entry.
        const Eigen::ArrayXd invstd = (l.var.array() + l.eps).sqrt().inverse();
        s.mul = invstd * l.gamma.array();
        s.add = l.beta.array() - l.mean.array() * s.mul.array();
        break;
      }
      case LayerKind::kCReLU:
        if (width > std::numeric_limits<int>::max() / 2) return invalidArgument(name + ": output too wide");
        s.out = 2 * width;
        break;
      case LayerKind::kReLU:
      case LayerKind::kTanh:
        break;
      case LayerKind::kScale:
        POISE_RETURN_IF_ERROR(vecCheck(l.scale, "scale"));
        break;
      case LayerKind::kLayerNorm:
        POISE_RETURN_IF_ERROR(vecCheck(l.gamma, "gamma"));
        POISE_RETURN_IF_ERROR(vecCheck(l.beta, "beta"));
        if (!std::isfinite(l.eps) || l.eps <= 0.0) return invalidArgument(name + ": eps must be finite and positive, got " + std::to_string(l.eps));
        break;
      case LayerKind::kClamp:
        if (!std::isfinite(l.clip) || l.clip <= 0.0) return invalidArgument(name + ": clip must be finite and positive, got " + std::to_string(l.clip));
        break;
      default:
        return invalidArgument(name + ": unknown layer kind " + std::to_string(static_cast<uint32_t>(l.kind)));
    }
    width = s.out;
    max_width = std::max(max_width, width);
    prev = l.kind;
    p.steps_.push_back(std::move(s));
  }
  if (width != meta.action_size) {
    return invalidArgument("layer " + std::to_string(layers.size() - 1) + " (" + layerKindName(layers.back().kind) +
                           "): the network outputs " + std::to_string(width) + " values but action_size is " +
                           std::to_string(meta.action_size));
  }
  p.meta_ = std::move(meta);
  p.layers_ = std::move(layers);
  p.max_width_ = max_width;
  return p;
}

// ---------------------------------------------------------------------------------------------
// Forward pass

void Policy::forward(const double* state, double* action, double* a, double* b, int* nz) const {
  const double* src = state;
  double* cur = nullptr;  // the workspace buffer holding the current activation, once there is one
  for (size_t i = 0; i < steps_.size(); ++i) {
    const Step& s = steps_[i];
    const Layer& l = layers_[i];
    // Linear needs a buffer distinct from its input; the element-wise layers work in place.
    double* dst = s.kind == LayerKind::kLinear ? (cur == a ? b : a) : (cur ? cur : a);
    switch (s.kind) {
      case LayerKind::kLinear:
        if (s.weight_f.size()) {
          // The kernel compacts its input in place: the state is copied to the free buffer first
          // (a dense input just has no zeros to skip); a workspace input is dead after this layer.
          double* in = cur;
          if (!in) in = std::copy_n(src, s.in, dst == a ? b : a) - s.in;
          sparseLinear(s.weight_f.data(), l.weight.rows(), l.weight.cols(), l.bias.data(), in, nz, dst);
        } else if (s.sparse_input) {  // cur: ReLU/CReLU output, a workspace buffer
          sparseLinear(l.weight.data(), l.weight.rows(), l.weight.cols(), l.bias.data(), cur, nz, dst);
        } else {
          denseLinear(l, src, dst);
        }
        break;
      case LayerKind::kBatchNorm: {
        Eigen::Map<const Eigen::ArrayXd> x(src, s.in);
        Eigen::Map<Eigen::ArrayXd>(dst, s.out) = x * s.mul.array() + s.add.array();
        break;
      }
      case LayerKind::kReLU:
        reluInto(src, dst, s.in, false);
        break;
      case LayerKind::kCReLU:
        // Negative half first so an in-place pass still reads the original values.
        reluInto(src, dst + s.in, s.in, true);
        reluInto(src, dst, s.in, false);
        break;
      case LayerKind::kTanh:
        for (int j = 0; j < s.in; ++j) dst[j] = std::tanh(src[j]);
        break;
      case LayerKind::kScale: {
        Eigen::Map<const Eigen::ArrayXd> x(src, s.in);
        Eigen::Map<Eigen::ArrayXd>(dst, s.out) = x * l.scale.array();
        break;
      }
      case LayerKind::kLayerNorm: {
        // Biased variance over the features, as torch::nn::LayerNorm computes it.
        Eigen::Map<const Eigen::ArrayXd> x(src, s.in);
        const double mean = x.mean();
        const double invstd = 1.0 / std::sqrt((x - mean).square().mean() + l.eps);
        Eigen::Map<Eigen::ArrayXd>(dst, s.out) = (x - mean) * invstd * l.gamma.array() + l.beta.array();
        break;
      }
      case LayerKind::kClamp: {
        Eigen::Map<const Eigen::ArrayXd> x(src, s.in);
        Eigen::Map<Eigen::ArrayXd>(dst, s.out) = x.max(-l.clip).min(l.clip);
        break;
      }
    }
    src = cur = dst;
  }
  if (meta_.residual.empty()) {
    std::copy_n(src, meta_.action_size, action);
    return;
  }
  const DlsBaselineConfig base = policyBaseConfig(meta_);
  dlsBaseAction(state, meta_.action_size, meta_.action_bound, base, action);
  const double cap = dlsRampCap(state, meta_.action_size, meta_.action_bound, base);
  const double clip = meta_.residual_clip_to_ramp ? cap : meta_.action_bound;
  const double k = meta_.residual_correction_ramped ? cap / (base.speed * meta_.action_bound) : 1.0;
  for (int j = 0; j < meta_.action_size; ++j) action[j] = std::clamp(action[j] + k * src[j], -clip, clip);
}

void Policy::act(const Eigen::Ref<const Eigen::VectorXd>& state, Eigen::Ref<Eigen::VectorXd> action,
                 Workspace& ws) const {
  POISE_DEMAND(state.size() == meta_.state_size);
  POISE_DEMAND(action.size() == meta_.action_size);
  if (ws.a.size() < max_width_) ws.a.resize(max_width_);
  if (ws.b.size() < max_width_) ws.b.resize(max_width_);
  if (ws.nz.size() < max_width_) ws.nz.resize(max_width_);
  forward(state.data(), action.data(), ws.a.data(), ws.b.data(), ws.nz.data());
}

Eigen::VectorXd Policy::act(const Eigen::VectorXd& state) const {
  Workspace ws;
  Eigen::VectorXd action(meta_.action_size);
  act(state, action, ws);
  return action;
}

Eigen::MatrixXd Policy::actBatch(const Eigen::MatrixXd& states) const {
  POISE_DEMAND(states.cols() == meta_.state_size);
  // Column-major copies make each sample contiguous; the per-sample kernels then give results
  // identical to act(). A layer-by-layer GEMM batch would differ in rounding and is not faster:
  // measured on 256 states, 17 ms against 6.7 ms (paper actor) and a tie (fast actor), because the
  // sparse kernels skip half the weights.
  const Eigen::MatrixXd in = states.transpose();
  Eigen::MatrixXd out(meta_.action_size, states.rows());
  Workspace ws;
  ws.a.resize(max_width_);
  ws.b.resize(max_width_);
  ws.nz.resize(max_width_);
  for (Eigen::Index r = 0; r < states.rows(); ++r) {
    forward(in.col(r).data(), out.col(r).data(), ws.a.data(), ws.b.data(), ws.nz.data());
  }
  return out.transpose();
}

// ---------------------------------------------------------------------------------------------
// Serialization

namespace {

uint64_t checksumOf(const uint8_t* data, size_t size) { return fnv1a64(data, size); }

// Little-endian regardless of the host, so files move between machines.
class Writer {
 public:
  void u32(uint32_t v) {
    for (int i = 0; i < 4; ++i) buf_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void u64(uint64_t v) {
    for (int i = 0; i < 8; ++i) buf_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
  void f64(double v) { u64(std::bit_cast<uint64_t>(v)); }
  void str(const std::string& s) {
    u32(static_cast<uint32_t>(s.size()));
    buf_.insert(buf_.end(), s.begin(), s.end());
  }
  void bytes(const char* p, size_t n) { buf_.insert(buf_.end(), p, p + n); }
  void vec(const Eigen::VectorXd& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) f64(v[i]);
  }
  std::vector<uint8_t>& buf() { return buf_; }

 private:
  std::vector<uint8_t> buf_;
};

// Bounds-checked reader over [0, end). Running out of bytes records what was being read, so a
// short file is reported as truncated rather than as a generic mismatch.
class Reader {
 public:
  Reader(const uint8_t* data, size_t end, size_t pos) : p_(data), end_(end), pos_(pos) {}
  bool need(uint64_t n, const std::string& what) {
    if (ran_out_) return false;
    if (n > end_ - pos_) {
      ran_out_ = true;
      what_ = what + " needs " + std::to_string(n) + " bytes at offset " + std::to_string(pos_) + " but only " +
              std::to_string(end_ - pos_) + " remain";
      return false;
    }
    return true;
  }
  uint32_t u32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p_[pos_ + i]) << (8 * i);
    pos_ += 4;
    return v;
  }
  uint64_t u64() {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p_[pos_ + i]) << (8 * i);
    pos_ += 8;
    return v;
  }
  double f64() { return std::bit_cast<double>(u64()); }
  bool readU32(uint32_t* v, const std::string& what) { return need(4, what) && (*v = u32(), true); }
  bool readU64(uint64_t* v, const std::string& what) { return need(8, what) && (*v = u64(), true); }
  bool readI32(int* v, const std::string& what) {
    return need(4, what) && (*v = static_cast<int32_t>(u32()), true);
  }
  bool readF64(double* v, const std::string& what) { return need(8, what) && (*v = f64(), true); }
  bool readStr(std::string* s, const std::string& what) {
    uint32_t n = 0;
    if (!readU32(&n, what + " length") || !need(n, what)) return false;
    s->assign(reinterpret_cast<const char*>(p_ + pos_), n);
    pos_ += n;
    return true;
  }
  bool readVec(Eigen::VectorXd* v, uint64_t n, const std::string& what) {
    if (!need(n * 8, what)) return false;  // n < 2^32, so n * 8 cannot overflow
    v->resize(static_cast<Eigen::Index>(n));
    for (uint64_t i = 0; i < n; ++i) (*v)[static_cast<Eigen::Index>(i)] = f64();
    return true;
  }
  bool ranOut() const { return ran_out_; }
  const std::string& what() const { return what_; }
  size_t pos() const { return pos_; }

 private:
  const uint8_t* p_;
  size_t end_;
  size_t pos_;
  bool ran_out_ = false;
  std::string what_;
};

std::vector<uint8_t> encode(const Policy& p) {
  Writer w;
  w.bytes(kMagic, sizeof(kMagic));
  const PolicyMeta& m = p.meta();
  const uint32_t flags = (m.residual_ramp_on_sum ? kRampOnSum : 0u) | (m.residual_clip_to_ramp ? kClipToRamp : 0u) |
                         (m.residual_correction_ramped ? kCorrectionRamped : 0u);
  const uint32_t format = m.residual.empty()                 ? 1
                          : flags != 0                        ? 4
                          : m.residual_limit_gain == 0.0      ? 2
                                                              : 3;  // the oldest that holds it
  w.u32(format);
  w.u64(m.robot_fingerprint);
  w.u64(m.version);
  w.i32(m.state_size);
  w.i32(m.action_size);
  w.f64(m.action_bound);
  w.str(m.state_layout);
  w.str(m.hand);
  w.str(m.preset);
  w.str(m.notes);
  if (!m.residual.empty()) {
    w.str(m.residual);
    w.f64(m.residual_speed);
    w.f64(m.residual_ramp_steps);
    if (format >= 3) w.f64(m.residual_limit_gain);
    if (format >= 4) w.u32(flags);
  }
  w.u32(static_cast<uint32_t>(p.layers().size()));
  for (const Layer& l : p.layers()) {
    w.u32(static_cast<uint32_t>(l.kind));
    switch (l.kind) {
      case LayerKind::kLinear:
        w.u32(static_cast<uint32_t>(l.weight.rows()));
        w.u32(static_cast<uint32_t>(l.weight.cols()));
        for (Eigen::Index r = 0; r < l.weight.rows(); ++r) {
          for (Eigen::Index c = 0; c < l.weight.cols(); ++c) w.f64(l.weight(r, c));
        }
        w.vec(l.bias);
        break;
      case LayerKind::kBatchNorm:
        w.u32(static_cast<uint32_t>(l.mean.size()));
        w.u32(1);
        w.vec(l.mean);
        w.vec(l.var);
        w.vec(l.gamma);
        w.vec(l.beta);
        w.f64(l.eps);
        break;
      case LayerKind::kScale:
        w.u32(static_cast<uint32_t>(l.scale.size()));
        w.u32(1);
        w.vec(l.scale);
        break;
      case LayerKind::kLayerNorm:
        w.u32(static_cast<uint32_t>(l.gamma.size()));
        w.u32(1);
        w.vec(l.gamma);
        w.vec(l.beta);
        w.f64(l.eps);
        break;
      case LayerKind::kClamp:  // one scalar: 0 rows, 1 column
        w.u32(0);
        w.u32(1);
        w.f64(l.clip);
        break;
      default:  // parameter-free
        w.u32(0);
        w.u32(0);
        break;
    }
  }
  const uint64_t sum = checksumOf(w.buf().data(), w.buf().size());
  w.u64(sum);
  return std::move(w.buf());
}

// Parses everything between the header and the checksum. Structural problems only; the values are
// validated afterwards by fromLayers().
Status decodeBody(Reader& r, uint32_t format, PolicyMeta* meta, std::vector<Layer>* layers) {
  auto truncated = [&]() { return dataLoss("truncated: " + r.what()); };
  if (!r.readU64(&meta->robot_fingerprint, "robot_fingerprint") || !r.readU64(&meta->version, "version") ||
      !r.readI32(&meta->state_size, "state_size") || !r.readI32(&meta->action_size, "action_size") ||
      !r.readF64(&meta->action_bound, "action_bound") || !r.readStr(&meta->state_layout, "state_layout") ||
      !r.readStr(&meta->hand, "hand") || !r.readStr(&meta->preset, "preset") || !r.readStr(&meta->notes, "notes")) {
    return truncated();
  }
  if (format >= 2 && (!r.readStr(&meta->residual, "residual") || !r.readF64(&meta->residual_speed, "residual_speed") ||
                      !r.readF64(&meta->residual_ramp_steps, "residual_ramp_steps"))) {
    return truncated();
  }
  if (format >= 3 && !r.readF64(&meta->residual_limit_gain, "residual_limit_gain")) return truncated();
  if (format >= 4) {
    uint32_t flags = 0;
    if (!r.readU32(&flags, "residual flags")) return truncated();
    // Version 4 exists only for the flags; none set is a writer bug, an unknown bit corruption.
    if (flags == 0 || (flags & ~(kRampOnSum | kClipToRamp | kCorrectionRamped)) != 0)
      return dataLoss("residual flags: expected bits 0 (ramp on sum), 1 (clip to ramp) and 2 (correction ramped), not none, "
                      "in a version 4 file, got " + std::to_string(flags));
    meta->residual_ramp_on_sum = (flags & kRampOnSum) != 0;
    meta->residual_clip_to_ramp = (flags & kClipToRamp) != 0;
    meta->residual_correction_ramped = (flags & kCorrectionRamped) != 0;
  }
  // Version 2 and later always write a residual; an empty one there is a writer bug, not a plain policy.
  if (format >= 2 && meta->residual.empty()) return dataLoss("residual: empty in a version " + std::to_string(format) + " file");
  uint32_t count = 0;
  if (!r.readU32(&count, "layer count")) return truncated();
  // Each layer takes at least 12 bytes; reject absurd counts before reserving.
  if (!r.need(uint64_t{count} * 12, std::to_string(count) + " layers")) return truncated();
  layers->reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    const std::string at = "layer " + std::to_string(i);
    uint32_t kind = 0, rows = 0, cols = 0;
    if (!r.readU32(&kind, at + " kind") || !r.readU32(&rows, at + " rows") || !r.readU32(&cols, at + " cols")) {
      return truncated();
    }
    Layer l;
    l.kind = static_cast<LayerKind>(kind);
    const std::string name = layerName(i, l.kind);
    auto shapeError = [&](const char* expected) {
      return dataLoss(name + ": stored shape " + std::to_string(rows) + "x" + std::to_string(cols) + ", expected " +
                      expected);
    };
    switch (l.kind) {
      case LayerKind::kLinear: {
        if (rows == 0 || cols == 0) return shapeError("a non-empty out x in");
        if (!r.need(uint64_t{rows} * cols * 8, name + " weight")) return truncated();
        l.weight.resize(rows, cols);
        for (uint32_t rr = 0; rr < rows; ++rr) {
          for (uint32_t c = 0; c < cols; ++c) l.weight(rr, c) = r.f64();
        }
        if (!r.readVec(&l.bias, rows, name + " bias")) return truncated();
        break;
      }
      case LayerKind::kBatchNorm:
        if (cols != 1) return shapeError("width x 1");
        if (!r.readVec(&l.mean, rows, name + " mean") || !r.readVec(&l.var, rows, name + " var") ||
            !r.readVec(&l.gamma, rows, name + " gamma") || !r.readVec(&l.beta, rows, name + " beta") ||
            !r.readF64(&l.eps, name + " eps")) {
          return truncated();
        }
        break;
      case LayerKind::kScale:
        if (cols != 1) return shapeError("width x 1");
        if (!r.readVec(&l.scale, rows, name + " scale")) return truncated();
        break;
      case LayerKind::kLayerNorm:
        if (cols != 1) return shapeError("width x 1");
        if (!r.readVec(&l.gamma, rows, name + " gamma") || !r.readVec(&l.beta, rows, name + " beta") ||
            !r.readF64(&l.eps, name + " eps"))
          return truncated();
        break;
      case LayerKind::kClamp:
        if (rows != 0 || cols != 1) return shapeError("0x1 (the clip)");
        if (!r.readF64(&l.clip, name + " clip")) return truncated();
        break;
      case LayerKind::kReLU:
      case LayerKind::kCReLU:
      case LayerKind::kTanh:
        if (rows != 0 || cols != 0) return shapeError("0x0 (no parameters)");
        break;
      default:
        return dataLoss(at + ": unknown layer kind " + std::to_string(kind));
    }
    layers->push_back(std::move(l));
  }
  return Status::Ok();
}

Status readFile(const std::string& path, std::vector<uint8_t>* bytes) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) return notFound(path + ": no such policy file");
    return ioError(path, "cannot open", err);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return invalidArgument(path + ": not a regular file");
  }
  bytes->resize(static_cast<size_t>(st.st_size));
  size_t got = 0;
  while (got < bytes->size()) {
    const ssize_t n = ::read(fd, bytes->data() + got, bytes->size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      return ioError(path, "read failed", err);
    }
    got += static_cast<size_t>(n);
  }
  ::close(fd);
  return Status::Ok();
}


}  // namespace

Status savePolicy(const Policy& p, const std::string& path) {
  const std::vector<uint8_t> bytes = encode(p);
  return writeFileAtomically(path, std::string(bytes.begin(), bytes.end()));
}

std::vector<uint8_t> encodePolicy(const Policy& p) { return encode(p); }

Result<Policy> loadPolicy(const std::string& path, uint64_t expected_fingerprint, int expected_state_size) {
  std::vector<uint8_t> bytes;
  POISE_RETURN_IF_ERROR(readFile(path, &bytes));
  return decodePolicy(bytes, path, expected_fingerprint, expected_state_size);
}

Result<Policy> decodePolicy(const std::vector<uint8_t>& bytes, const std::string& path, uint64_t expected_fingerprint,
                            int expected_state_size) {
  // A prefix of the magic is a cut-short policy file; anything else is some other file.
  const size_t magic_seen = std::min(bytes.size(), sizeof(kMagic));
  if (magic_seen > 0 && std::memcmp(bytes.data(), kMagic, magic_seen) != 0) {
    return invalidArgument(path + ": not a Poise policy file (magic is not \"POISEPOL\")");
  }
  if (bytes.size() < kHeaderSize + kChecksumSize) {
    return dataLoss(path + ": truncated: " + std::to_string(bytes.size()) + " bytes, shorter than the header");
  }
  Reader header(bytes.data(), bytes.size(), sizeof(kMagic));
  const uint32_t format = header.u32();
  if (format < 1 || format > kPolicyFormatVersion) {
    return invalidArgument(path + ": format version " + std::to_string(format) +
                           (format > kPolicyFormatVersion ? " is newer than" : " is not") +
                           " the versions this build reads (1 to " + std::to_string(kPolicyFormatVersion) +
                           "); re-export the policy or update poise");
  }

  const size_t body_end = bytes.size() - kChecksumSize;
  Reader r(bytes.data(), body_end, kHeaderSize);
  PolicyMeta meta;
  std::vector<Layer> layers;
  const Status parsed = decodeBody(r, format, &meta, &layers);
  Reader tail(bytes.data(), bytes.size(), body_end);
  const uint64_t stored = tail.u64();
  const uint64_t computed = checksumOf(bytes.data(), body_end);
  if (stored != computed) {
    // A short file fails both; say which, since "truncated" points at the copy, not the writer.
    if (r.ranOut()) return parsed.withContext(path);
    return dataLoss(path + ": checksum mismatch (stored " + hex64(stored) + ", computed " + hex64(computed) +
                    "); the file is corrupt");
  }
  if (!parsed.ok()) return parsed.withContext(path);
  if (r.pos() != body_end) {
    return dataLoss(path + ": " + std::to_string(body_end - r.pos()) + " unexpected bytes after the last layer");
  }

  if (expected_fingerprint != 0 && meta.robot_fingerprint != expected_fingerprint) {
    const std::string notes = meta.notes.size() > 160 ? meta.notes.substr(0, 160) + "..." : meta.notes;
    // Notes start "robot <name>; " since policies name their robot (poise policy migrate adds it).
    std::string made_for;
    if (meta.notes.rfind("robot ", 0) == 0 && meta.notes.find(';') != std::string::npos)
      made_for = " '" + meta.notes.substr(6, meta.notes.find(';') - 6) + "'";
    return invalidArgument(path + ": robot_fingerprint " + hex64(meta.robot_fingerprint) + " does not match the robot " +
                           hex64(expected_fingerprint) + ": the policy was trained for " +
                           (made_for.empty() ? "another robot or config" : "robot" + made_for + " (or another config of it)") +
                           (notes.empty() ? "" : " (its notes: " + notes + ")") +
                           "; serve this robot with --policy none (refinement only) or train a policy for it; a policy "
                           "made before fingerprints were semantic: poise policy migrate");
  }
  if (expected_state_size >= 0 && meta.state_size != expected_state_size) {
    return invalidArgument(path + ": state_size " + std::to_string(meta.state_size) +
                           " does not match the expected state size " + std::to_string(expected_state_size));
  }
  auto policy = Policy::fromLayers(std::move(meta), std::move(layers));
  if (!policy.ok()) return policy.status().withContext(path);
  return policy;
}

}  // namespace poise
