// Tests of the exported policy: layer semantics against hand-computed values and formulas, the
// forward kernels against a naive reference, the file format's round trip and its error paths.
#include "actor/policy.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "common/rng.h"

namespace poise {
namespace {

Eigen::MatrixXd randomMatrix(Rng& rng, int rows, int cols, double bound) {
  Eigen::MatrixXd m(rows, cols);
  for (int c = 0; c < cols; ++c)
    for (int r = 0; r < rows; ++r) m(r, c) = rng.uniform(-bound, bound);
  return m;
}

Eigen::VectorXd randomVector(Rng& rng, int n, double lo, double hi) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = rng.uniform(lo, hi);
  return v;
}

Layer randomLinear(Rng& rng, int in, int out) {
  const double b = 1.0 / std::sqrt(static_cast<double>(in));  // PyTorch's default init range
  return Layer::linear(randomMatrix(rng, out, in, b), randomVector(rng, out, -b, b));
}

Layer randomBatchNorm(Rng& rng, int n) {
  return Layer::batchNorm(randomVector(rng, n, -0.5, 0.5), randomVector(rng, n, 0.1, 2.0),
                          randomVector(rng, n, 0.5, 1.5), randomVector(rng, n, -0.2, 0.2));
}

PolicyMeta metaFor(int s, int a, double bound = 0.05) {
  PolicyMeta m;
  m.robot_fingerprint = 0x0123456789abcdefull;
  m.version = 42;
  m.state_size = s;
  m.action_size = a;
  m.action_bound = bound;
  m.state_layout = "paper";
  m.hand = "right";
  m.preset = "paper";
  m.notes = "unit test; 1000 steps";
  return m;
}

// The paper preset's actor: Linear(S,400) BN CReLU Linear(800,300) BN CReLU Linear(600,A) Tanh Scale.
Policy paperActor(uint64_t seed, int s = 52, int a = 13) {
  Rng rng(seed);
  std::vector<Layer> l;
  l.push_back(randomLinear(rng, s, 400));
  l.push_back(randomBatchNorm(rng, 400));
  l.push_back(Layer::crelu());
  l.push_back(randomLinear(rng, 800, 300));
  l.push_back(randomBatchNorm(rng, 300));
  l.push_back(Layer::crelu());
  l.push_back(randomLinear(rng, 600, a));
  l.push_back(Layer::tanh());
  l.push_back(Layer::scaleBy(Eigen::VectorXd::Constant(a, 0.05)));
  auto p = Policy::fromLayers(metaFor(s, a), std::move(l));
  EXPECT_TRUE(p.ok()) << p.status().message();
  return std::move(p).value();
}

// The fast preset's actor: Linear(S,256) ReLU Linear(256,256) ReLU Linear(256,A) Tanh Scale.
Policy fastActor(uint64_t seed, int s = 52, int a = 13) {
  Rng rng(seed);
  std::vector<Layer> l;
  l.push_back(randomLinear(rng, s, 256));
  l.push_back(Layer::relu());
  l.push_back(randomLinear(rng, 256, 256));
  l.push_back(Layer::relu());
  l.push_back(randomLinear(rng, 256, a));
  l.push_back(Layer::tanh());
  l.push_back(Layer::scaleBy(Eigen::VectorXd::Constant(a, 0.05)));
  PolicyMeta m = metaFor(s, a);
  m.preset = "fast";
  auto p = Policy::fromLayers(m, std::move(l));
  EXPECT_TRUE(p.ok()) << p.status().message();
  return std::move(p).value();
}

// Naive dense forward straight from the layer definitions, the reference for the fast kernels.
Eigen::VectorXd referenceForward(const Policy& p, Eigen::VectorXd x) {
  for (const Layer& l : p.layers()) {
    switch (l.kind) {
      case LayerKind::kLinear: x = l.weight * x + l.bias; break;
      case LayerKind::kBatchNorm:
        x = ((x - l.mean).array() / (l.var.array() + l.eps).sqrt() * l.gamma.array() + l.beta.array()).matrix();
        break;
      case LayerKind::kReLU: x = x.cwiseMax(0.0); break;
      case LayerKind::kCReLU: {
        Eigen::VectorXd y(2 * x.size());
        y << x.cwiseMax(0.0), (-x).cwiseMax(0.0);
        x = y;
        break;
      }
      case LayerKind::kTanh: x = x.array().tanh().matrix(); break;
      case LayerKind::kScale: x = x.cwiseProduct(l.scale); break;
      case LayerKind::kLayerNorm: {
        const double mean = x.mean();
        double var = 0.0;
        for (Eigen::Index i = 0; i < x.size(); ++i) var += (x[i] - mean) * (x[i] - mean);
        var /= static_cast<double>(x.size());
        x = ((x.array() - mean) / std::sqrt(var + l.eps) * l.gamma.array() + l.beta.array()).matrix();
        break;
      }
      case LayerKind::kClamp: x = x.cwiseMax(-l.clip).cwiseMin(l.clip); break;
    }
  }
  return x;
}

// A fresh file name per test: ctest runs tests as parallel processes.
std::string tempPath(const std::string& tag) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return ::testing::TempDir() + "/policy_" + info->name() + "_" + tag + "_" + std::to_string(::getpid()) + ".pol";
}

std::vector<char> readBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void writeBytes(const std::string& path, const std::vector<char>& b) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(b.data(), static_cast<std::streamsize>(b.size()));
}

// The format's checksum, written out independently of the library.
uint64_t fnv1a(const std::vector<char>& b, size_t n) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<uint8_t>(b[i]);
    h *= 0x100000001b3ull;
  }
  return h;
}

// Rewrites the trailing checksum so an edited file passes it and reaches the later checks.
void reseal(std::vector<char>& b) {
  const uint64_t sum = fnv1a(b, b.size() - 8);
  for (int i = 0; i < 8; ++i) b[b.size() - 8 + i] = static_cast<char>(sum >> (8 * i));
}

// Offset of the first layer record: header, fixed meta fields, the four strings, layer count.
size_t firstLayerOffset(const PolicyMeta& m) {
  return 12 + 32 + 16 + m.state_layout.size() + m.hand.size() + m.preset.size() + m.notes.size() + 4;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// ---- Layer semantics

TEST(Policy, HandComputedTinyNetworkWithEveryLayerKind) {
  // 2 -> Linear 3 -> BatchNorm -> CReLU (6) -> Linear 1 -> Tanh -> Scale. Values chosen so every
  // intermediate is exact in binary.
  Eigen::MatrixXd w1(3, 2);
  w1 << 1, 1, 2, -1, -1, -1;
  Eigen::VectorXd b1(3);
  b1 << 0.5, 0, 1;
  Eigen::VectorXd mean(3), var(3), gamma(3), beta(3);
  mean << 0.5, 1, -1;
  var << 3.75, 0.75, 0.75;  // + eps 0.25 -> sd 2, 1, 1
  gamma << 1, 2, 0.5;
  beta << 0, 1, 0;
  Eigen::MatrixXd w2(1, 6);
  w2 << 1, 2, 3, 4, -1, 2;
  Eigen::VectorXd b2(1);
  b2 << 0.25;
  std::vector<Layer> layers = {Layer::linear(w1, b1),
                               Layer::batchNorm(mean, var, gamma, beta, 0.25),
                               Layer::crelu(),
                               Layer::linear(w2, b2),
                               Layer::tanh(),
                               Layer::scaleBy(Eigen::VectorXd::Constant(1, 0.1))};
  auto p = Policy::fromLayers(metaFor(2, 1, 0.1), layers);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->maxWidth(), 6);

  // x = (1, 2): linear (3.5, 0, -2); bn ((3.5-0.5)/2*1+0, (0-1)/1*2+1, (-2+1)/1*0.5+0) = (1.5, -1, -0.5);
  // crelu (1.5, 0, 0, 0, 1, 0.5); linear 1.5 + 0 + 0 + 0 - 1 + 1 + 0.25 = 1.75; tanh; * 0.1.
  Eigen::VectorXd x(2);
  x << 1, 2;
  const Eigen::VectorXd y = p->act(x);
  ASSERT_EQ(y.size(), 1);
  EXPECT_DOUBLE_EQ(y[0], 0.1 * std::tanh(1.75));
}

TEST(Policy, HandComputedReluNetwork) {
  Eigen::MatrixXd w1(3, 2);
  w1 << 1, -1, -2, 1, 0.5, 0.5;
  Eigen::MatrixXd w2(1, 3);
  w2 << 2, 3, 4;
  auto p = Policy::fromLayers(metaFor(2, 1), {Layer::linear(w1, Eigen::VectorXd::Zero(3)), Layer::relu(),
                                               Layer::linear(w2, Eigen::VectorXd::Constant(1, -1.0))});
  ASSERT_TRUE(p.ok()) << p.status().message();
  Eigen::VectorXd x(2);
  x << 1, 2;
  // linear (-1, 0, 1.5); relu (0, 0, 1.5); linear 4 * 1.5 - 1 = 5.
  EXPECT_DOUBLE_EQ(p->act(x)[0], 5.0);
  x << -2, 1;  // linear (-3, 5, -0.5); relu (0, 5, 0); 15 - 1 = 14
  EXPECT_DOUBLE_EQ(p->act(x)[0], 14.0);
}

TEST(Policy, CReluDoublesTheWidth) {
  auto p = Policy::fromLayers(metaFor(3, 6), {Layer::crelu()});
  ASSERT_TRUE(p.ok()) << p.status().message();
  Eigen::VectorXd x(3), expected(6);
  x << 1.5, -2, 0;
  expected << 1.5, 0, 0, 0, 2, 0;
  EXPECT_EQ(p->act(x), expected);

  // A chain that forgets the doubling is rejected, naming the layer that reads the wrong width.
  auto bad = Policy::fromLayers(metaFor(3, 2), {Layer::crelu(), Layer::linear(Eigen::MatrixXd::Ones(2, 3),
                                                                              Eigen::VectorXd::Zero(2))});
  ASSERT_FALSE(bad.ok());
  EXPECT_TRUE(contains(bad.status().message(), "layer 1 (kLinear)")) << bad.status().message();
  EXPECT_TRUE(contains(bad.status().message(), "6 wide")) << bad.status().message();
}

TEST(Policy, BatchNormMatchesItsFormula) {
  Rng rng(3);
  const int n = 17;
  Layer bn = randomBatchNorm(rng, n);
  bn.eps = 1e-3;
  auto p = Policy::fromLayers(metaFor(n, n), {bn});
  ASSERT_TRUE(p.ok()) << p.status().message();
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd x = randomVector(rng, n, -3, 3);
    const Eigen::VectorXd y = p->act(x);
    for (int i = 0; i < n; ++i) {
      const double expected = (x[i] - bn.mean[i]) / std::sqrt(bn.var[i] + bn.eps) * bn.gamma[i] + bn.beta[i];
      EXPECT_NEAR(y[i], expected, 1e-14 * (1 + std::abs(expected))) << "entry " << i;
    }
  }
}

// A normalised, clipped state into a layer-normalised trunk (learner.state_clip, learner.layer_norm):
// the kernels equal the naive forward, the clip bites on the scaled inputs, the file round-trips
// bit for bit, and bad parameters are rejected naming the layer and field.
TEST(Policy, LayerNormAndClampMatchTheirFormulasAndRoundTrip) {
  Rng rng(21);
  const int s = 20, a = 13;
  std::vector<Layer> l;
  l.push_back(randomBatchNorm(rng, s));
  l.push_back(Layer::clampTo(1.5));
  l.push_back(randomLinear(rng, s, 32));
  l.push_back(Layer::layerNorm(randomVector(rng, 32, 0.5, 1.5), randomVector(rng, 32, -0.2, 0.2)));
  l.push_back(Layer::crelu());
  l.push_back(randomLinear(rng, 64, a));
  l.push_back(Layer::tanh());
  auto p = Policy::fromLayers(metaFor(s, a), l);
  ASSERT_TRUE(p.ok()) << p.status().message();
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd x = randomVector(rng, s, -6, 6);
    const Eigen::VectorXd got = p->act(x), want = referenceForward(*p, x);
    for (int i = 0; i < a; ++i) EXPECT_NEAR(got[i], want[i], 1e-12) << "entry " << i;
  }
  // The clip changes the answer: without it the same network answers otherwise.
  std::vector<Layer> unclipped = l;
  unclipped.erase(unclipped.begin() + 1);
  auto q = Policy::fromLayers(metaFor(s, a), unclipped);
  ASSERT_TRUE(q.ok());
  const Eigen::VectorXd big = Eigen::VectorXd::Constant(s, 50.0);
  EXPECT_GT((p->act(big) - q->act(big)).norm(), 1e-3);

  const std::string path = tempPath("ln");
  ASSERT_TRUE(savePolicy(*p, path).ok());
  auto back = loadPolicy(path);
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_EQ(back->layers().size(), l.size());
  EXPECT_EQ(back->layers()[1].clip, 1.5);
  EXPECT_EQ(back->layers()[3].gamma, l[3].gamma);
  EXPECT_EQ(back->layers()[3].eps, l[3].eps);
  const Eigen::MatrixXd states = randomMatrix(rng, 10, s, 5.0);
  EXPECT_EQ(p->actBatch(states), back->actBatch(states));
  std::filesystem::remove(path);

  std::vector<Layer> bad = l;
  bad[1].clip = 0.0;
  auto r = Policy::fromLayers(metaFor(s, a), bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("layer 1 (kClamp): clip"), std::string::npos) << r.status().message();
  bad = l;
  bad[3].beta = Eigen::VectorXd::Zero(31);
  r = Policy::fromLayers(metaFor(s, a), bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("layer 3 (kLayerNorm): beta"), std::string::npos) << r.status().message();
}

TEST(Policy, KernelsMatchANaiveDenseForward) {
  for (const Policy& p : {paperActor(11), fastActor(12)}) {
    Rng rng(5);
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::VectorXd x = randomVector(rng, p.stateSize(), -1, 1);
      const Eigen::VectorXd ref = referenceForward(p, x);
      const Eigen::VectorXd y = p.act(x);
      ASSERT_EQ(y.size(), p.actionSize());
      EXPECT_LE((y - ref).cwiseAbs().maxCoeff(), 1e-13) << p.meta().preset << " trial " << trial;
    }
  }
}

// The same networks with float32-valued weights, as every LibTorch export has: they run on the
// float32 kernels (AVX-512 sums four products in float32), which stay within 1e-6 of the double
// reference, and act() still equals actBatch() bit for bit.
Policy withFloat32Weights(const Policy& p) {
  std::vector<Layer> layers = p.layers();
  for (Layer& l : layers)
    if (l.kind == LayerKind::kLinear) l.weight = l.weight.cast<float>().cast<double>();
  auto out = Policy::fromLayers(p.meta(), std::move(layers));
  EXPECT_TRUE(out.ok()) << out.status().message();
  return *out;
}

TEST(Policy, Float32WeightKernelsMatchANaiveDenseForward) {
  for (const Policy& p : {withFloat32Weights(paperActor(13)), withFloat32Weights(fastActor(14))}) {
    Rng rng(6);
    Eigen::MatrixXd states(20, p.stateSize());
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::VectorXd x = randomVector(rng, p.stateSize(), -1, 1);
      states.row(trial) = x.transpose();
      const Eigen::VectorXd ref = referenceForward(p, x);
      const Eigen::VectorXd y = p.act(x);
      EXPECT_LE((y - ref).cwiseAbs().maxCoeff(), 1e-6) << p.meta().preset << " trial " << trial;
      EXPECT_TRUE(y.allFinite());
    }
    const Eigen::MatrixXd batch = p.actBatch(states);
    for (int trial = 0; trial < 20; ++trial) EXPECT_EQ(Eigen::VectorXd(batch.row(trial).transpose()), p.act(states.row(trial).transpose()));
  }
}

TEST(Policy, ActEqualsActBatchRowWise) {
  for (const Policy& p : {paperActor(21), fastActor(22)}) {
    Rng rng(6);
    const Eigen::MatrixXd states = randomMatrix(rng, 33, p.stateSize(), 1.0);
    const Eigen::MatrixXd actions = p.actBatch(states);
    ASSERT_EQ(actions.rows(), 33);
    ASSERT_EQ(actions.cols(), p.actionSize());
    Policy::Workspace ws;
    Eigen::VectorXd a(p.actionSize());
    for (int r = 0; r < states.rows(); ++r) {
      p.act(states.row(r).transpose(), a, ws);
      EXPECT_EQ(Eigen::VectorXd(actions.row(r).transpose()), a) << "row " << r;  // bit for bit
    }
  }
}

TEST(Policy, ActionsStayWithinTheBound) {
  const Policy p = paperActor(31);
  Rng rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd a = p.act(randomVector(rng, p.stateSize(), -50, 50));
    EXPECT_LE(a.cwiseAbs().maxCoeff(), 0.05);
  }
}

TEST(Policy, WorkspaceIsReusedWithoutReallocation) {
  const Policy p = paperActor(41);
  Policy::Workspace ws;
  Eigen::VectorXd a(p.actionSize());
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(p.stateSize(), 0.1);
  p.act(x, a, ws);
  EXPECT_EQ(ws.a.size(), p.maxWidth());
  EXPECT_EQ(p.maxWidth(), 800);
  const double* pa = ws.a.data();
  const double* pb = ws.b.data();
  const Eigen::VectorXd first = a;
  p.act(x, a, ws);
  EXPECT_EQ(ws.a.data(), pa);
  EXPECT_EQ(ws.b.data(), pb);
  EXPECT_EQ(a, first);
}

TEST(Policy, ConcurrentActWithPerThreadWorkspacesMatchesSerial) {
  const Policy p = paperActor(45);
  Rng rng(10);
  const Eigen::MatrixXd states = randomMatrix(rng, 64, p.stateSize(), 1.0);
  const Eigen::MatrixXd expected = p.actBatch(states);
  std::vector<Eigen::MatrixXd> got(4, Eigen::MatrixXd(states.rows(), p.actionSize()));
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      Policy::Workspace ws;
      Eigen::VectorXd a(p.actionSize());
      for (int r = 0; r < states.rows(); ++r) {
        p.act(states.row(r).transpose(), a, ws);
        got[t].row(r) = a.transpose();
      }
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(got[t], expected) << "thread " << t;
}

TEST(Policy, NanStatePropagatesToTheAction) {
  const Policy p = fastActor(51);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(p.stateSize());
  x[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(p.act(x).array().isNaN().all());
}

// ---- Validation

TEST(Policy, FromLayersRejectsAShapeChainMismatchNamingTheLayer) {
  Rng rng(8);
  auto p = Policy::fromLayers(metaFor(4, 2), {randomLinear(rng, 4, 5), Layer::relu(), randomLinear(rng, 6, 2)});
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.status().message(), "layer 2 (kLinear): weight has 6 columns but its input is 5 wide");

  Layer lin = randomLinear(rng, 4, 5);
  lin.bias.resize(4);
  p = Policy::fromLayers(metaFor(4, 5), {lin});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 0 (kLinear): bias has 4 entries")) << p.status().message();

  Layer bn = randomBatchNorm(rng, 5);
  bn.var.resize(3);
  p = Policy::fromLayers(metaFor(4, 5), {randomLinear(rng, 4, 5), bn});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 1 (kBatchNorm): var has 3 entries")) << p.status().message();

  bn = randomBatchNorm(rng, 5);
  bn.var[2] = -1;
  p = Policy::fromLayers(metaFor(4, 5), {randomLinear(rng, 4, 5), bn});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 1 (kBatchNorm): var has a negative entry")) << p.status().message();

  p = Policy::fromLayers(metaFor(4, 3), {randomLinear(rng, 4, 5), Layer::scaleBy(Eigen::VectorXd::Ones(3))});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 1 (kScale): scale has 3 entries")) << p.status().message();

  p = Policy::fromLayers(metaFor(4, 3), {randomLinear(rng, 4, 5)});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 0 (kLinear): the network outputs 5 values but action_size is 3"))
      << p.status().message();

  lin = randomLinear(rng, 4, 5);
  lin.weight(1, 1) = std::numeric_limits<double>::infinity();
  p = Policy::fromLayers(metaFor(4, 5), {lin});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 0 (kLinear): weight has a non-finite entry")) << p.status().message();

  p = Policy::fromLayers(metaFor(0, 5), {randomLinear(rng, 4, 5)});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "state_size")) << p.status().message();

  p = Policy::fromLayers(metaFor(4, 4), {});
  ASSERT_FALSE(p.ok());

  Layer odd;
  odd.kind = static_cast<LayerKind>(99);
  p = Policy::fromLayers(metaFor(4, 4), {odd});
  ASSERT_FALSE(p.ok());
  EXPECT_TRUE(contains(p.status().message(), "layer 0 (unknown): unknown layer kind 99")) << p.status().message();
}

// ---- File format

TEST(PolicyFile, SaveLoadRoundTripIsBitIdentical) {
  for (const Policy& p : {paperActor(61), fastActor(62)}) {
    const std::string path = tempPath(p.meta().preset);
    ASSERT_TRUE(savePolicy(p, path).ok());
    auto q = loadPolicy(path, p.meta().robot_fingerprint, p.stateSize());
    ASSERT_TRUE(q.ok()) << q.status().message();

    const PolicyMeta &a = p.meta(), &b = q->meta();
    EXPECT_EQ(a.robot_fingerprint, b.robot_fingerprint);
    EXPECT_EQ(a.version, b.version);
    EXPECT_EQ(a.state_size, b.state_size);
    EXPECT_EQ(a.action_size, b.action_size);
    EXPECT_EQ(a.action_bound, b.action_bound);
    EXPECT_EQ(a.state_layout, b.state_layout);
    EXPECT_EQ(a.hand, b.hand);
    EXPECT_EQ(a.preset, b.preset);
    EXPECT_EQ(a.notes, b.notes);
    ASSERT_EQ(p.layers().size(), q->layers().size());
    for (size_t i = 0; i < p.layers().size(); ++i) {
      const Layer &x = p.layers()[i], &y = q->layers()[i];
      EXPECT_EQ(x.kind, y.kind);
      EXPECT_EQ(x.weight, y.weight) << "layer " << i;
      EXPECT_EQ(x.bias, y.bias);
      EXPECT_EQ(x.mean, y.mean);
      EXPECT_EQ(x.var, y.var);
      EXPECT_EQ(x.gamma, y.gamma);
      EXPECT_EQ(x.beta, y.beta);
      EXPECT_EQ(x.scale, y.scale);
      if (x.kind == LayerKind::kBatchNorm) {
        EXPECT_EQ(x.eps, y.eps);
      }
    }

    Rng rng(9);
    const Eigen::MatrixXd states = randomMatrix(rng, 50, p.stateSize(), 2.0);
    EXPECT_EQ(p.actBatch(states), q->actBatch(states));  // bit for bit
    std::filesystem::remove(path);
  }
}

TEST(PolicyFile, LayoutStartsWithMagicVersionAndEndsWithChecksum) {
  const Policy p = fastActor(71, 4, 2);
  const std::string path = tempPath("layout");
  ASSERT_TRUE(savePolicy(p, path).ok());
  const std::vector<char> b = readBytes(path);
  ASSERT_GT(b.size(), 20u);
  EXPECT_EQ(std::string(b.data(), 8), "POISEPOL");
  EXPECT_EQ(b[8], 1);  // format version, little-endian u32
  EXPECT_EQ(b[9] | b[10] | b[11], 0);
  uint64_t stored = 0;
  for (int i = 0; i < 8; ++i) stored |= static_cast<uint64_t>(static_cast<uint8_t>(b[b.size() - 8 + i])) << (8 * i);
  EXPECT_EQ(stored, fnv1a(b, b.size() - 8));
  std::filesystem::remove(path);
}

TEST(PolicyFile, CorruptedByteIsAChecksumErrorNamingTheFile) {
  const Policy p = fastActor(81);
  const std::string path = tempPath("corrupt");
  ASSERT_TRUE(savePolicy(p, path).ok());
  std::vector<char> b = readBytes(path);
  b[b.size() / 2] ^= 0x10;  // inside the weights
  writeBytes(path, b);
  auto q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kDataLoss);
  EXPECT_TRUE(contains(q.status().message(), path + ": checksum mismatch")) << q.status().message();

  // The checksum itself corrupted reads the same.
  b[b.size() / 2] ^= 0x10;
  b.back() ^= 0x01;
  writeBytes(path, b);
  q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_TRUE(contains(q.status().message(), path + ": checksum mismatch")) << q.status().message();
  std::filesystem::remove(path);
}

TEST(PolicyFile, TruncatedFileIsReportedAsTruncated) {
  const Policy p = paperActor(91);
  const std::string path = tempPath("full");
  ASSERT_TRUE(savePolicy(p, path).ok());
  const std::vector<char> full = readBytes(path);
  const std::string cut = tempPath("cut");
  for (size_t len : {size_t{0}, size_t{5}, size_t{12}, size_t{30}, full.size() / 3, full.size() - 9, full.size() - 1}) {
    writeBytes(cut, std::vector<char>(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(len)));
    auto q = loadPolicy(cut);
    ASSERT_FALSE(q.ok()) << "length " << len;
    EXPECT_EQ(q.status().code(), StatusCode::kDataLoss) << "length " << len;
    EXPECT_TRUE(contains(q.status().message(), cut + ": truncated")) << q.status().message();
  }
  // Extra bytes after a valid file are caught too (by the checksum, which then covers them).
  std::vector<char> longer = full;
  longer.push_back(0);
  writeBytes(cut, longer);
  EXPECT_FALSE(loadPolicy(cut).ok());
  std::filesystem::remove(path);
  std::filesystem::remove(cut);
}

TEST(PolicyFile, WrongMagicIsNotAPolicyFile) {
  const std::string path = tempPath("magic");
  writeBytes(path, std::vector<char>(64, 'x'));
  auto q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(contains(q.status().message(), path + ": not a Poise policy file")) << q.status().message();
  std::filesystem::remove(path);
}

TEST(PolicyFile, FutureFormatVersionIsAClearError) {
  const Policy p = fastActor(101, 4, 2);
  const std::string path = tempPath("future");
  ASSERT_TRUE(savePolicy(p, path).ok());
  std::vector<char> b = readBytes(path);
  b[8] = 7;
  writeBytes(path, b);
  auto q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(contains(q.status().message(), path + ": format version 7 is newer than the versions this build reads (1 to 4)"))
      << q.status().message();
  std::filesystem::remove(path);
}

// A residual policy of the guarded layout (13 joints: 187 state values).
Policy residualActor(uint64_t seed) {
  const Policy net = fastActor(seed, 187, 13);
  PolicyMeta m = net.meta();
  m.state_layout = "guarded";
  m.residual = "dls";
  m.residual_speed = 0.5;
  m.residual_ramp_steps = 20;
  auto p = Policy::fromLayers(m, net.layers());
  EXPECT_TRUE(p.ok()) << p.status().message();
  return std::move(p).value();
}

// Builds a policy from meta and layers, saves it to path and loads it back, checking the robot
// fingerprint and the 187 state values; a failed step fails the test.
void buildSaveLoad(const PolicyMeta& m, const std::vector<Layer>& layers, const std::string& path,
                   std::optional<Policy>* built, std::optional<Policy>* loaded) {
  auto b = Policy::fromLayers(m, layers);
  ASSERT_TRUE(b.ok()) << b.status().message();
  ASSERT_TRUE(savePolicy(*b, path).ok());
  auto l = loadPolicy(path, m.robot_fingerprint, 187);
  ASSERT_TRUE(l.ok()) << l.status().message();
  built->emplace(std::move(b).value());
  loaded->emplace(std::move(l).value());
}

TEST(PolicyFile, ResidualPolicyIsVersion2AndRoundTrips) {
  const Policy p = residualActor(141);
  const std::string path = tempPath("residual");
  ASSERT_TRUE(savePolicy(p, path).ok());
  EXPECT_EQ(readBytes(path)[8], 2);  // the residual fields need version 2
  auto q = loadPolicy(path, p.meta().robot_fingerprint, 187);
  ASSERT_TRUE(q.ok()) << q.status().message();
  EXPECT_EQ(q->meta().residual, "dls");
  EXPECT_EQ(q->meta().residual_speed, 0.5);
  EXPECT_EQ(q->meta().residual_ramp_steps, 20);
  Rng rng(10);
  const Eigen::MatrixXd states = randomMatrix(rng, 20, 187, 1.0);
  EXPECT_EQ(p.actBatch(states), q->actBatch(states));
  // The residual changes the action: the same network without it acts differently.
  const Policy plain = fastActor(141, 187, 13);
  EXPECT_GT((plain.actBatch(states) - p.actBatch(states)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LE(p.actBatch(states).cwiseAbs().maxCoeff(), 0.05 + 1e-15);  // clipped to the bound
  // Cut inside the residual fields: truncated, naming the field being read.
  const std::vector<char> full = readBytes(path);
  const std::string cut = tempPath("residual_cut");
  const std::string name = "dls";
  const auto residual_at = std::search(full.begin(), full.end(), name.begin(), name.end());
  ASSERT_NE(residual_at, full.end());
  // Half of residual_speed, then 8 bytes the reader takes for the checksum.
  writeBytes(cut, std::vector<char>(full.begin(), residual_at + 3 + 4 + 8));
  auto r = loadPolicy(cut);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(contains(r.status().message(), "residual_speed")) << r.status().message();
  std::filesystem::remove(path);
  std::filesystem::remove(cut);
}

// A base with joint-limit avoidance needs version 3; the gain round-trips and changes the action.
TEST(PolicyFile, ResidualWithLimitGainIsVersion3AndRoundTrips) {
  const Policy v2 = residualActor(161);
  PolicyMeta m = v2.meta();
  m.residual_limit_gain = 0.3;
  auto p = Policy::fromLayers(m, v2.layers());
  ASSERT_TRUE(p.ok()) << p.status().message();
  const std::string path = tempPath("residual_v3");
  ASSERT_TRUE(savePolicy(*p, path).ok());
  EXPECT_EQ(readBytes(path)[8], 3);
  auto q = loadPolicy(path, m.robot_fingerprint, 187);
  ASSERT_TRUE(q.ok()) << q.status().message();
  EXPECT_EQ(q->meta().residual_limit_gain, 0.3);
  Rng rng(11);
  // Rooms in [0, 1] so the limit step acts.
  Eigen::MatrixXd states = randomMatrix(rng, 20, 187, 1.0);
  states.middleCols(8 * 13 + 17, 26) = states.middleCols(8 * 13 + 17, 26).cwiseAbs().cwiseMin(1.0);
  EXPECT_EQ(p->actBatch(states), q->actBatch(states));
  EXPECT_GT((v2.actBatch(states) - p->actBatch(states)).cwiseAbs().maxCoeff(), 1e-6);
  // Cut inside residual_limit_gain: truncated, naming it.
  const std::vector<char> full = readBytes(path);
  const std::string name = "dls";
  const auto residual_at = std::search(full.begin(), full.end(), name.begin(), name.end());
  ASSERT_NE(residual_at, full.end());
  const std::string cut = tempPath("residual_v3_cut");
  writeBytes(cut, std::vector<char>(full.begin(), residual_at + 3 + 16 + 4 + 8));
  auto r = loadPolicy(cut);
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(contains(r.status().message(), "residual_limit_gain")) << r.status().message();
  std::filesystem::remove(path);
  std::filesystem::remove(cut);
}

// A base whose ramp caps the summed step, or a sum clipped to the ramp, needs version 4; the flags
// round-trip and change the action (with the limit step there is a null-space term for the ramp
// to treat differently).
TEST(PolicyFile, ResidualWithRampOnSumIsVersion4AndRoundTrips) {
  const Policy v2 = residualActor(171);
  PolicyMeta m = v2.meta();
  m.residual_limit_gain = 0.3;
  auto v3 = Policy::fromLayers(m, v2.layers());
  ASSERT_TRUE(v3.ok()) << v3.status().message();
  m.residual_ramp_on_sum = true;
  const std::string path = tempPath("residual_v4");
  std::optional<Policy> p, q;
  ASSERT_NO_FATAL_FAILURE(buildSaveLoad(m, v2.layers(), path, &p, &q));
  EXPECT_EQ(readBytes(path)[8], 4);
  EXPECT_TRUE(q->meta().residual_ramp_on_sum);
  Rng rng(12);
  Eigen::MatrixXd states = randomMatrix(rng, 20, 187, 1.0);
  states.middleCols(8 * 13 + 17, 26) = states.middleCols(8 * 13 + 17, 26).cwiseAbs().cwiseMin(1.0);
  states.middleCols(2 * 13 + 13, 13).setZero();  // from rest, so the ramp's cap binds
  EXPECT_EQ(p->actBatch(states), q->actBatch(states));
  EXPECT_GT((v3->actBatch(states) - p->actBatch(states)).cwiseAbs().maxCoeff(), 1e-6);
  // Clipped to the ramped cap too: both flags round-trip; from rest the action stays under the
  // ramp's first step (0.5 * 0.05 / 20), where the bound-clipped one does not.
  m.residual_clip_to_ramp = true;
  std::optional<Policy> clipped, c;
  ASSERT_NO_FATAL_FAILURE(buildSaveLoad(m, v2.layers(), path, &clipped, &c));
  EXPECT_TRUE(c->meta().residual_ramp_on_sum && c->meta().residual_clip_to_ramp);
  EXPECT_EQ(clipped->actBatch(states), c->actBatch(states));
  EXPECT_LE(c->actBatch(states).cwiseAbs().maxCoeff(), 0.5 * 0.05 / 20 + 1e-15);
  EXPECT_GT(p->actBatch(states).cwiseAbs().maxCoeff(), 0.5 * 0.05 / 20 + 1e-6);
  // And the correction scaled to the ramp: all three flags round-trip, and from rest (cap 1/20 of
  // the top) the ramped correction moves the action less than the fixed one.
  m.residual_correction_ramped = true;
  std::optional<Policy> ramped, d;
  ASSERT_NO_FATAL_FAILURE(buildSaveLoad(m, v2.layers(), path, &ramped, &d));
  EXPECT_TRUE(d->meta().residual_ramp_on_sum && d->meta().residual_clip_to_ramp && d->meta().residual_correction_ramped);
  EXPECT_EQ(ramped->actBatch(states), d->actBatch(states));
  PolicyMeta base_only = m;
  auto zero_net = Policy::fromLayers(base_only, {Layer::linear(Eigen::MatrixXd::Zero(13, 187), Eigen::VectorXd::Zero(13))});
  ASSERT_TRUE(zero_net.ok()) << zero_net.status().message();
  const Eigen::MatrixXd base_actions = zero_net->actBatch(states);
  EXPECT_LT((d->actBatch(states) - base_actions).cwiseAbs().sum(), (c->actBatch(states) - base_actions).cwiseAbs().sum());
  // The flags' u32 given an unknown bit and resealed: corrupt, naming the field.
  std::vector<char> b = readBytes(path);
  const std::string name = "dls";
  const auto residual_at = std::search(b.begin(), b.end(), name.begin(), name.end());
  ASSERT_NE(residual_at, b.end());
  EXPECT_EQ(*(residual_at + 3 + 24), 7);
  *(residual_at + 3 + 24) = 8;
  reseal(b);
  writeBytes(path, b);
  auto r = loadPolicy(path);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_TRUE(contains(r.status().message(), "residual flags: expected bits 0 (ramp on sum), 1 (clip to ramp) and 2 (correction ramped)")) << r.status().message();
  std::filesystem::remove(path);
}

TEST(Policy, ResidualFieldsAreValidatedNamingTheField) {
  const Policy p = residualActor(151);
  auto with = [&](auto edit) {
    PolicyMeta m = p.meta();
    edit(m);
    return Policy::fromLayers(m, p.layers()).status().message();
  };
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual = "pid"; }), "residual: expected")) << "";
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_speed = 0.0; }), "residual_speed"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_speed = 1.5; }), "residual_speed"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_ramp_steps = -1; }), "residual_ramp_steps"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_ramp_steps = 2.5; }), "residual_ramp_steps"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_ramp_steps = std::nan(""); }), "residual_ramp_steps"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_limit_gain = -0.1; }), "residual_limit_gain"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_limit_gain = 2.5; }), "residual_limit_gain"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual_limit_gain = std::nan(""); }), "residual_limit_gain"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual = ""; m.residual_limit_gain = 0.3; }), "residual_limit_gain: must be 0 without a residual"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual = ""; m.residual_ramp_on_sum = true; }), "residual_ramp_on_sum: must be 0 without a residual"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual = ""; m.residual_clip_to_ramp = true; }), "residual_clip_to_ramp: must be 0 without a residual"));
  EXPECT_TRUE(contains(with([](PolicyMeta& m) { m.residual = ""; m.residual_correction_ramped = true; }), "residual_correction_ramped: must be 0 without a residual"));
  // A residual on a state other than the guarded layout's names the layout and its size.
  const Policy small = fastActor(152, 52, 13);
  PolicyMeta m = small.meta();
  m.residual = "dls";
  m.residual_speed = 0.5;
  m.state_layout = "paper";
  EXPECT_TRUE(contains(Policy::fromLayers(m, small.layers()).status().message(), "needs state_layout guarded, got 'paper'"));
  m.state_layout = "guarded";
  const std::string msg = Policy::fromLayers(m, small.layers()).status().message();
  EXPECT_TRUE(contains(msg, "residual: the dls base needs the guarded layout's 187 state values")) << msg;
}

TEST(PolicyFile, ChecksummedButInvalidContentIsRejectedNamingTheLayer) {
  const Policy p = fastActor(131, 4, 2);
  const std::string path = tempPath("content");
  ASSERT_TRUE(savePolicy(p, path).ok());
  const std::vector<char> good = readBytes(path);

  // state_size (offset 28) edited to 3: the first Linear no longer fits the chain.
  std::vector<char> b = good;
  b[28] = 3;
  reseal(b);
  writeBytes(path, b);
  auto q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().message(), path + ": layer 0 (kLinear): weight has 4 columns but its input is 3 wide");

  // Layer 1 (ReLU) given an unknown kind tag.
  b = good;
  const size_t layer1 = firstLayerOffset(p.meta()) + 12 + (256 * 4 + 256) * 8;
  ASSERT_EQ(b[layer1], static_cast<char>(LayerKind::kReLU));
  b[layer1] = 9;
  reseal(b);
  writeBytes(path, b);
  q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(q.status().message(), path + ": layer 1: unknown layer kind 9");

  // Bytes after the last layer, under a valid checksum.
  b = good;
  b.insert(b.end() - 8, 3, '\0');
  reseal(b);
  writeBytes(path, b);
  q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().message(), path + ": 3 unexpected bytes after the last layer");
  std::filesystem::remove(path);
}

TEST(PolicyFile, FingerprintAndStateSizeMismatchesNameTheField) {
  const Policy p = fastActor(111);
  const std::string path = tempPath("fp");
  ASSERT_TRUE(savePolicy(p, path).ok());

  auto q = loadPolicy(path, 0xfeedull);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
  const std::string said = q.status().message();
  EXPECT_EQ(said.rfind(path + ": robot_fingerprint 0x0123456789abcdef does not match the robot 0x000000000000feed: ", 0), 0u) << said;
  // What to do about it: the policy's own description, and the ways out.
  EXPECT_NE(said.find("(its notes: unit test; 1000 steps)"), std::string::npos) << said;
  EXPECT_NE(said.find("--policy none"), std::string::npos) << said;

  q = loadPolicy(path, 0, 40);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(contains(q.status().message(), path + ": state_size 52 does not match")) << q.status().message();
  EXPECT_TRUE(contains(q.status().message(), "40")) << q.status().message();

  EXPECT_TRUE(loadPolicy(path, 0x0123456789abcdefull, 52).ok());
  EXPECT_TRUE(loadPolicy(path, 0, -1).ok());
  std::filesystem::remove(path);
}

TEST(PolicyFile, MissingFileIsNotFoundNamingThePath) {
  const std::string path = tempPath("missing");
  auto q = loadPolicy(path);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(contains(q.status().message(), path)) << q.status().message();
}

TEST(PolicyFile, AtomicWriteLeavesNoTempFileAndReplacesTheOld) {
  const std::string path = tempPath("atomic");
  ASSERT_TRUE(savePolicy(fastActor(121, 4, 2), path).ok());
  EXPECT_TRUE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));

  Policy second = fastActor(122, 6, 3);
  ASSERT_TRUE(savePolicy(second, path).ok());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  auto q = loadPolicy(path);
  ASSERT_TRUE(q.ok()) << q.status().message();
  EXPECT_EQ(q->stateSize(), 6);

  // A directory that does not exist fails cleanly, leaving nothing behind.
  const std::string bad = ::testing::TempDir() + "/no_such_dir_" + std::to_string(::getpid()) + "/p.pol";
  const Status st = savePolicy(second, bad);
  EXPECT_FALSE(st.ok());
  EXPECT_TRUE(contains(st.message(), bad + ".tmp")) << st.message();
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace poise
