// Learner properties: network shapes and bounds; soft-update arithmetic (paper Eq. 7); the Eigen
// export equals LibTorch's forward pass; checkpoints round-trip and reject corruption; a seeded
// short training run on a tiny reach task reduces the hand error.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "actor/evaluation.h"
#include "common/config.h"
#include "learner/agent.h"
#include "learner/critic_diagnostics.h"
#include "learner/trainer.h"
#include "tests/test_support.h"

namespace poise {
namespace {

LearnerConfig paperConfig() {
  LearnerConfig c;  // defaults are the paper's: 400-300, CReLU, batch norm, tau 0.001
  c.seed = 3;
  return c;
}

SampleBatch randomBatch(int B, int S, int A, double bound, Rng& rng) {
  SampleBatch b;
  b.size = B;
  auto fill = [&](std::vector<float>& v, size_t n, double lo, double hi) {
    v.resize(n);
    for (float& x : v) x = static_cast<float>(rng.uniform(lo, hi));
  };
  fill(b.state, B * S, -1, 1);
  fill(b.next_state, B * S, -1, 1);
  fill(b.action, B * A, -bound, bound);
  fill(b.reward, B, -2, 0);
  b.terminal.assign(B, 0.0f);
  b.weight.assign(B, 1.0f);
  b.key.assign(B, 0);
  b.policy_version.assign(B, 0);
  return b;
}

TEST(Networks, ShapesAndBounds) {
  const LearnerConfig c = paperConfig();
  Actor actor(52, 13, 0.05, c);
  Critic critic(52, 13, 0.05, c);
  EXPECT_EQ(actor->trunk->outputWidth(), 600);  // CReLU doubles the 300 units
  actor->eval();
  const torch::Tensor s = torch::randn({7, 52}) * 10;
  const torch::Tensor a = actor->forward(s);
  EXPECT_EQ(a.sizes(), (std::vector<int64_t>{7, 13}));
  EXPECT_LE(a.abs().max().item<double>(), 0.05 + 1e-7);
  EXPECT_EQ(critic->forward(s, a).sizes(), (std::vector<int64_t>{7, 1}));
}

TEST(Networks, SoftUpdateArithmetic) {
  torch::nn::Linear target(2, 2), source(2, 2);
  torch::NoGradGuard ng;
  target->weight.fill_(1.0);
  source->weight.fill_(3.0);
  target->bias.fill_(-1.0);
  source->bias.fill_(1.0);
  softUpdate(*target, *source, 0.25);
  EXPECT_NEAR(target->weight[0][0].item<double>(), 0.25 * 3 + 0.75 * 1, 1e-7);
  EXPECT_NEAR(target->bias[1].item<double>(), 0.25 * 1 + 0.75 * -1, 1e-7);
  softUpdate(*target, *source, 1.0);
  EXPECT_TRUE(torch::equal(target->weight, source->weight));
}

TEST(Networks, SoftUpdateTracksBatchNormStatistics) {
  torch::nn::BatchNorm1d target(3), source(3);
  source->train();
  source->forward(torch::randn({16, 3}) + 5);
  const double src_mean = source->running_mean[0].item<double>(), tgt_mean = target->running_mean[0].item<double>();
  softUpdate(*target, *source, 0.1);
  EXPECT_NEAR(target->running_mean[0].item<double>(), 0.1 * src_mean + 0.9 * tgt_mean, 1e-6);
}

void expectExportMatchesTorch(const LearnerConfig& c, int S = 52) {
  Agent agent(S, 13, 0.05, c);
  Rng rng(4);
  for (int k = 0; k < 5; ++k) agent.update(randomBatch(c.batch_size, S, 13, 0.05, rng));  // non-trivial BN statistics
  PolicyMeta meta;
  meta.state_layout = S == 52 ? "paper" : S == ReachEnv::stateSizeFor("guarded", 13) ? "guarded" : "extended";
  const Policy policy = agent.exportPolicy(meta);
  EXPECT_EQ(policy.meta().residual, c.residual == "none" ? "" : c.residual);
  // Scaled so some rows' actions reach the bound (the clip of a residual action is exercised).
  const torch::Tensor s = torch::randn({32, S}) * (S == 52 ? 2.0 : 0.05);
  const torch::Tensor a = agent.act(s).to(torch::kFloat64);
  Eigen::MatrixXd states(32, S);
  for (int i = 0; i < 32; ++i)
    for (int j = 0; j < S; ++j) states(i, j) = s[i][j].item<float>();
  const Eigen::MatrixXd eig = policy.actBatch(states);
  double worst = 0;
  for (int i = 0; i < 32; ++i)
    for (int j = 0; j < 13; ++j) worst = std::max(worst, std::abs(eig(i, j) - a[i][j].item<double>()));
  EXPECT_LT(worst, 1e-5);
}

TEST(Networks, EigenExportEqualsLibTorchPaperActor) { expectExportMatchesTorch(paperConfig()); }

// The fast preset's network shape, small: two ReLU layers, no batch norm.
LearnerConfig smallReluConfig() {
  LearnerConfig c = paperConfig();
  c.hidden = "64,64";
  c.activation = "relu";
  c.batch_norm = false;
  return c;
}

TEST(Networks, EigenExportEqualsLibTorchReluActor) {
  LearnerConfig c = smallReluConfig();
  c.twin_critics = true;
  c.policy_delay = 2;
  c.target_noise = 0.2;
  expectExportMatchesTorch(c);
}

TEST(Networks, EigenExportEqualsLibTorchResidualActor) {
  LearnerConfig c = smallReluConfig();
  c.normalize_states = true;
  c.residual = "dls";
  const int S = ReachEnv::stateSizeFor("guarded", 13);
  expectExportMatchesTorch(c, S);
  c.residual_scale = 0.2;  // a bounded correction
  expectExportMatchesTorch(c, S);
  c.residual_limit_gain = 0.5;  // and a base with joint-limit avoidance (policy file version 3)
  expectExportMatchesTorch(c, S);
  c.residual_ramp_on = "sum";  // and the ramp on the summed step (version 4)
  expectExportMatchesTorch(c, S);
  c.residual_clip = "ramp";  // and the sum clipped to the base's ramped cap
  expectExportMatchesTorch(c, ReachEnv::stateSizeFor("guarded", 13));
  c.residual_correction = "ramped";  // and the correction scaled to that cap
  expectExportMatchesTorch(c, ReachEnv::stateSizeFor("guarded", 13));
}

// Layer norm in the actor exports as kLayerNorm, the state clip as kClamp after the normaliser:
// the Eigen policy still equals LibTorch's forward pass (states scaled so the clip bites).
TEST(Networks, EigenExportEqualsLibTorchLayerNormAndStateClip) {
  LearnerConfig c = paperConfig();
  c.batch_norm = false;
  c.layer_norm = "both";
  expectExportMatchesTorch(c);
  c.normalize_states = true;
  c.state_clip = 0.5;
  expectExportMatchesTorch(c);
  c.layer_norm = "critic";  // the actor then has no normalisation layer at all
  c.batch_norm = true;      // but batch norm where layer norm is not
  expectExportMatchesTorch(c);
}

TEST(Agent, NormalisationConfigErrorsNameTheField) {
  LearnerConfig c = paperConfig();
  c.layer_norm = "everywhere";
  EXPECT_NE(c.validate().message().find("learner.layer_norm"), std::string::npos);
  c = paperConfig();
  c.state_clip = 5.0;  // without normalize_states there is nothing to clip
  EXPECT_NE(c.validate().message().find("learner.state_clip"), std::string::npos);
  c.normalize_states = true;
  EXPECT_TRUE(c.validate().ok());
  c.state_clip = -1.0;
  EXPECT_NE(c.validate().message().find("learner.state_clip"), std::string::npos);
}

// A critic fed rewards of -5 per step with gamma 0.99 heads for -500; given a feasible range of
// [-10, 0] and target_clip its targets stay inside it, so its Q does too. Without the clip the
// same updates count targets out of range and Q leaves it. (A fast target, tau 0.05, and small
// networks so the value iteration gets far in a second.)
TEST(Agent, TargetClipKeepsQInTheFeasibleRange) {
  auto run = [](bool clip) {
    LearnerConfig c = paperConfig();
    c.batch_norm = false;
    c.target_clip = clip;
    c.hidden = "64,64";
    c.tau = 0.05;
    c.critic_lr = 3e-3;
    Agent agent(20, 13, 0.05, c);
    agent.setValueRange(-10.0, 0.0);
    Rng rng(11);
    SampleBatch b = randomBatch(64, 20, 13, 0.05, rng);
    for (float& r : b.reward) r = -5.0f;
    b.next_state = b.state;  // a fixed point: Q(s) = -5 + 0.99 Q(s)
    UpdateMetrics m;
    int out = 0;
    for (int k = 0; k < 800; ++k) {
      m = agent.update(b);
      out += m.targets_out_of_range;
    }
    return std::make_pair(m, out);
  };
  const auto [clipped, clipped_out] = run(true);
  const auto [plain, plain_out] = run(false);
  EXPECT_GT(clipped.mean_q, -11.0) << "clipped targets bound Q";
  EXPECT_LT(plain.mean_q, -20.0) << "the unclipped critic follows -5 / (1 - 0.99)";
  EXPECT_GT(plain_out, 0);
  EXPECT_GT(clipped_out, 0) << "out-of-range targets are counted before the clip";
  EXPECT_EQ(clipped.q_values.size(), 64u);
}

// Percentiles of a known distribution, shares of counted rows, a bounded reservoir, and reset.
TEST(CriticDiagnostics, SummarisesAnIntervalWithBoundedMemory) {
  CriticDiagnostics d(5, 4096);
  EXPECT_TRUE(std::isnan(d.summary().q_mean));
  EXPECT_TRUE(std::isnan(d.summary().actions_near_bound));
  // 1000 updates of 64 Q values spread uniformly over [-100, 0]; loss = update index.
  for (int u = 0; u < 1000; ++u) {
    std::vector<float> q(64);
    for (int i = 0; i < 64; ++i) q[i] = -100.0f * static_cast<float>((u * 64 + i) % 1000) / 999.0f;
    d.add(static_cast<double>(u), q, u % 2 == 0 ? 8 : 0, u % 4 == 0 ? 13 : 0, u % 2 == 0 ? 13 * 64 : 0);
  }
  const CriticSummary s = d.summary();
  EXPECT_EQ(s.updates, 1000);
  EXPECT_NEAR(s.q_mean, -50.0, 0.1);
  EXPECT_NEAR(s.q_p01, -99.0, 1.5);  // from a 4096-value reservoir of 64,000
  EXPECT_NEAR(s.q_p99, -1.0, 1.5);
  EXPECT_NEAR(s.critic_loss_median, 499.5, 1.0);  // every loss kept: fewer than the reservoir
  EXPECT_NEAR(s.targets_out_of_range, 8.0 * 500 / 64000, 1e-12);
  EXPECT_NEAR(s.actions_near_bound, 13.0 * 250 / (13.0 * 64 * 500), 1e-12);
  const std::string row = s.csvRow();
  EXPECT_EQ(std::count(row.begin(), row.end(), ','), 5);
  const std::string header = CriticSummary::csvHeader();
  EXPECT_EQ(std::count(header.begin(), header.end(), ','), 5);
  d.reset();
  EXPECT_EQ(d.summary().updates, 0);
  EXPECT_TRUE(std::isnan(d.summary().q_p99));
}

// The pre-activation penalty pulls the actor off the bound: same seed and batches, the penalised
// actor's actions are smaller and fewer of them sit within 5% of the bound.
TEST(Agent, PreActivationPenaltyPullsActionsOffTheBound) {
  auto run = [](double preact_l2) {
    LearnerConfig c = paperConfig();
    c.batch_norm = false;
    c.hidden = "64,64";
    c.actor_lr = 3e-3;
    c.preact_l2 = preact_l2;
    Agent agent(20, 13, 0.05, c);
    Rng rng(12);
    int near = 0, counted = 0;
    for (int k = 0; k < 300; ++k) {
      const UpdateMetrics m = agent.update(randomBatch(64, 20, 13, 0.05, rng));
      if (k >= 200) near += m.actions_near_bound, counted += m.actions_counted;
    }
    torch::manual_seed(2);
    const torch::Tensor s = torch::rand({256, 20}) * 2 - 1;
    return std::make_pair(agent.act(s).abs().mean().item<double>(), static_cast<double>(near) / counted);
  };
  const auto [plain_mean, plain_near] = run(0.0);
  const auto [penalised_mean, penalised_near] = run(1.0);
  EXPECT_LT(penalised_mean, 0.7 * plain_mean);
  EXPECT_LE(penalised_near, plain_near);
  LearnerConfig c = paperConfig();
  c.preact_l2 = -1;
  EXPECT_NE(c.validate().message().find("learner.preact_l2"), std::string::npos);
}

TEST(Agent, ResidualConfigErrorsNameTheField) {
  LearnerConfig c;
  c.residual = "pid";
  EXPECT_NE(c.validate().message().find("learner.residual"), std::string::npos);
  c.residual = "dls";
  c.residual_speed = 0;
  EXPECT_NE(c.validate().message().find("learner.residual_speed"), std::string::npos);
  c.residual_speed = 0.5;
  c.residual_limit_gain = -1;
  EXPECT_NE(c.validate().message().find("learner.residual_limit_gain"), std::string::npos);
  c.residual_limit_gain = 0.75;
  c.residual_ramp_on = "both";
  EXPECT_NE(c.validate().message().find("learner.residual_ramp_on: expected 'hand' or 'sum', got 'both'"), std::string::npos)
      << c.validate().message();
  c.residual_ramp_on = "sum";
  c.residual_clip = "cap";
  EXPECT_NE(c.validate().message().find("learner.residual_clip: expected 'bound' or 'ramp', got 'cap'"), std::string::npos)
      << c.validate().message();
  c.residual_clip = "ramp";
  c.residual_correction = "relative";
  EXPECT_NE(c.validate().message().find("learner.residual_correction: expected 'fixed' or 'ramped', got 'relative'"), std::string::npos)
      << c.validate().message();
  TrainConfig t;
  t.learner.residual = "dls";
  t.env.state = "extended";
  EXPECT_NE(t.validate().message().find("learner.residual: the dls base reads the guarded state"), std::string::npos) << t.validate().message();
}

// Burn-in: the critic learns from the first update, the actor only after actor_burn_in updates.
// The committed presets load and validate; `paper` is the paper's section III.B and `fast` the
// guarded residual recipe the shipped residual policy was trained with (docs/presets.md).
TEST(Presets, CommittedPresetsLoadAndSayWhatTheDocsSay) {
  const std::string configs = std::filesystem::path(POISE_MODELS_DIR).parent_path().string() + "/configs/";
  TrainConfig paper, fast;
  ASSERT_TRUE(loadTrainConfig(configs + "paper.yaml", {}, &paper).ok());
  ASSERT_TRUE(paper.validate().ok()) << paper.validate().message();
  EXPECT_EQ(paper.learner.hidden, "400,300");
  EXPECT_TRUE(paper.learner.batch_norm);
  EXPECT_EQ(paper.learner.tau, 0.001);
  EXPECT_FALSE(paper.learner.twin_critics);
  EXPECT_EQ(paper.learner.residual, "none");
  EXPECT_EQ(paper.env.motion, "start");
  EXPECT_EQ(paper.learner.critic_weight_decay, 0.0);
  ASSERT_TRUE(loadTrainConfig(configs + "fast.yaml", {}, &fast).ok());
  ASSERT_TRUE(fast.validate().ok()) << fast.validate().message();
  EXPECT_EQ(fast.env.state, "guarded");
  EXPECT_EQ(fast.learner.residual, "dls");
  EXPECT_EQ(fast.learner.residual_limit_gain, 0.75);
  EXPECT_EQ(fast.learner.residual_scale, 0.1);
  EXPECT_EQ(fast.learner.actor_burn_in, 20000);
  EXPECT_TRUE(fast.learner.twin_critics);
  auto shipped = loadPolicy(std::string(POISE_MODELS_DIR) + "/poise_fast_residual_policy.bin");
  ASSERT_TRUE(shipped.ok()) << shipped.status().message();
  EXPECT_EQ(shipped->meta().state_layout, fast.env.state);
  EXPECT_EQ(shipped->meta().residual_limit_gain, fast.learner.residual_limit_gain);
  EXPECT_EQ(shipped->meta().residual_speed, fast.learner.residual_speed);
  EXPECT_EQ(shipped->meta().residual_ramp_on_sum, fast.learner.residual_ramp_on == "sum");
  EXPECT_EQ(shipped->meta().residual_clip_to_ramp, fast.learner.residual_clip == "ramp");
  EXPECT_EQ(shipped->meta().residual_correction_ramped, fast.learner.residual_correction == "ramped");
}

// `paper_td3` is the paper preset with exactly the additions its header and docs/presets.md
// (finding 18) name, and nothing else: every other value, seeds included, is paper.yaml's.
TEST(Presets, PaperTd3IsThePaperPresetWithItsNamedAdditionsOnly) {
  const std::string configs = std::filesystem::path(POISE_MODELS_DIR).parent_path().string() + "/configs/";
  auto dump = [](const std::string& path, const std::vector<std::string>& overrides) {
    TrainConfig c;
    const Status st = loadTrainConfig(path, overrides, &c);
    EXPECT_TRUE(st.ok()) << st.message();
    ConfigBinder b;
    c.bind(b);
    return b.dump();
  };
  const std::string paper_plus = dump(configs + "paper.yaml",
                                      {"preset=paper_td3", "learner.twin_critics=true", "learner.target_noise=0.2",
                                       "learner.target_noise_clip=0.5", "learner.policy_delay=2", "replay.her_fraction=0.8",
                                       "env.state=guarded", "env.unsafe_penalty=add", "train.total_steps=205000"});
  EXPECT_EQ(dump(configs + "paper_td3.yaml", {}), paper_plus);
}

TEST(Agent, ActorWaitsForItsBurnIn) {
  LearnerConfig c = paperConfig();
  c.batch_norm = false;
  c.actor_burn_in = 10;
  Agent agent(20, 13, 0.05, c);
  Rng rng(7);
  const SampleBatch b = randomBatch(64, 20, 13, 0.05, rng);
  const torch::Tensor actor_before = agent.actor()->head->weight.clone(), critic_before = agent.critic()->head->weight.clone();
  for (int k = 0; k < 10; ++k) EXPECT_FALSE(agent.update(b).actor_updated);
  EXPECT_TRUE(torch::equal(agent.actor()->head->weight, actor_before));
  EXPECT_FALSE(torch::equal(agent.critic()->head->weight, critic_before));
  EXPECT_TRUE(agent.update(b).actor_updated);
  EXPECT_FALSE(torch::equal(agent.actor()->head->weight, actor_before));
}

// learner.actor_q_normalize: the actor's -Q term is divided by the batch's mean |Q|, so without
// an action penalty its loss is -mean(Q) / mean(|Q|), in [-1, 1] whatever the return's scale
// (here the Q of rewards in [-100, 0] is well below -1); unnormalised it is -mean(Q) itself.
TEST(Agent, NormalisedActorLossIsScaleFree) {
  auto actor_loss = [](bool normalise) {
    LearnerConfig c = paperConfig();
    c.batch_norm = false;
    c.actor_burn_in = 100;
    c.actor_q_normalize = normalise;
    c.action_l2 = 0.0;
    Agent agent(20, 13, 0.05, c);
    Rng rng(9);
    SampleBatch b = randomBatch(64, 20, 13, 0.05, rng);
    for (float& r : b.reward) r *= 50.0f;  // returns of tens, as the environment's are
    UpdateMetrics m;
    for (int k = 0; k <= 100; ++k) m = agent.update(b);
    EXPECT_TRUE(m.actor_updated);
    return m.actor_loss;
  };
  const double normalised = actor_loss(true), plain = actor_loss(false);
  EXPECT_LE(std::abs(normalised), 1.0 + 1e-6) << normalised;
  EXPECT_GT(normalised, 0.9) << "every Q of this batch is negative";
  EXPECT_GT(plain, 10.0) << plain;
}

TEST(Agent, CriticLossFallsOnAFixedBatch) {
  LearnerConfig c = paperConfig();
  c.critic_lr = 1e-3;
  Agent agent(20, 13, 0.05, c);
  Rng rng(6);
  const SampleBatch b = randomBatch(64, 20, 13, 0.05, rng);
  const double first = agent.update(b).critic_loss;
  double last = first;
  for (int k = 0; k < 200; ++k) last = agent.update(b).critic_loss;
  EXPECT_LT(last, 0.5 * first);
  EXPECT_EQ(agent.updates(), 201u);
}

// DDPG's L2 on the critic: same seed, same batch, the decayed critic ends with smaller weights,
// the actor is untouched by it; a negative decay is rejected by name.
TEST(Agent, CriticWeightDecayShrinksOnlyTheCritic) {
  auto sq_norm = [](torch::nn::Module& m) {
    double s = 0.0;
    for (const auto& p : m.parameters()) s += p.pow(2).sum().item<double>();
    return s;
  };
  LearnerConfig c = paperConfig();
  c.batch_norm = false;
  c.actor_lr = 1e-12;  // the actor barely moves, so both critics see the same target actions
  Rng rng(6);
  const SampleBatch b = randomBatch(64, 20, 13, 0.05, rng);
  Agent plain(20, 13, 0.05, c);
  c.critic_weight_decay = 0.5;
  Agent decayed(20, 13, 0.05, c);
  EXPECT_DOUBLE_EQ(sq_norm(*plain.critic()), sq_norm(*decayed.critic()));
  for (int k = 0; k < 100; ++k) {
    plain.update(b);
    decayed.update(b);
  }
  EXPECT_LT(sq_norm(*decayed.critic()), 0.9 * sq_norm(*plain.critic()));
  EXPECT_NEAR(sq_norm(*decayed.actor()), sq_norm(*plain.actor()), 1e-6 * sq_norm(*plain.actor()));
  c.critic_weight_decay = -0.1;
  EXPECT_NE(c.validate().message().find("learner.critic_weight_decay"), std::string::npos);
}

TEST(Agent, CheckpointRoundTripAndCorruption) {
  LearnerConfig c = paperConfig();
  Rng rng(8);
  Agent a(20, 13, 0.05, c);
  for (int k = 0; k < 3; ++k) a.update(randomBatch(64, 20, 13, 0.05, rng));
  const std::string path = ::testing::TempDir() + "/agent_ckpt.bin";
  ASSERT_TRUE(a.saveCheckpoint(path, "hello 42").ok());
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  Agent b(20, 13, 0.05, c);
  auto extra = b.loadCheckpoint(path);
  ASSERT_TRUE(extra.ok()) << extra.status().message();
  EXPECT_EQ(*extra, "hello 42");
  EXPECT_EQ(b.updates(), 3u);
  const torch::Tensor s = torch::randn({4, 20});
  EXPECT_TRUE(torch::allclose(a.act(s), b.act(s)));
  // Both continue identically: same batch, same result.
  const SampleBatch next = randomBatch(64, 20, 13, 0.05, rng);
  EXPECT_DOUBLE_EQ(a.update(next).critic_loss, b.update(next).critic_loss);

  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  bytes[bytes.size() / 2] ^= 0x5a;
  std::ofstream(path, std::ios::binary) << bytes;
  auto bad = b.loadCheckpoint(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("checksum"), std::string::npos) << bad.status().message();
  Agent wrong(21, 13, 0.05, c);
  ASSERT_TRUE(a.saveCheckpoint(path, "").ok());
  auto mismatch = wrong.loadCheckpoint(path);
  ASSERT_FALSE(mismatch.ok());
  EXPECT_NE(mismatch.status().message().find("shape"), std::string::npos) << mismatch.status().message();
}

// A tiny reach task (goals within 0.25 rad of the start, 30 steps, no stability penalty): a seeded
// run of the fast preset's method (TD3 + hindsight + state normalisation + action penalty) must cut
// the final hand error well below the untrained policy's, which barely moves.
TEST(Training, SeededShortRunReducesTheError) {
  TrainConfig cfg;
  cfg.robot = test::defaultRobotPath();
  cfg.preset = "tiny";
  cfg.env.goal_joint_radius = 0.25;
  cfg.env.max_steps = 30;
  cfg.env.seed = 5;
  cfg.learner.hidden = "64,64";
  cfg.learner.activation = "relu";
  cfg.learner.batch_norm = false;
  cfg.learner.actor_lr = 1e-3;
  cfg.learner.critic_lr = 1e-3;
  cfg.learner.tau = 0.005;
  cfg.learner.gamma = 0.95;
  cfg.learner.batch_size = 64;
  cfg.learner.twin_critics = true;
  cfg.learner.target_noise = 0.2;
  cfg.learner.policy_delay = 2;
  cfg.learner.normalize_states = true;
  cfg.learner.action_l2 = 1.0;
  cfg.env.kappa = 0.0;
  cfg.env.unsafe_penalty = "add";  // so an unsafe step still pays for its distance
  cfg.replay.capacity = 30000;
  cfg.replay.her_fraction = 0.8;
  cfg.noise.sigma_start = 0.3;
  cfg.noise.sigma_min = 0.1;
  cfg.noise.decay_steps = 3000;
  cfg.total_steps = 10000;
  cfg.warmup_steps = 1000;
  cfg.eval_every = 1000000;
  cfg.eval_trials = 50;
  cfg.checkpoint_every = 1000000;
  cfg.out_dir = ::testing::TempDir() + "/tiny_run";
  std::filesystem::remove_all(cfg.out_dir);  // a new run: an earlier one there is refused (train.overwrite)

  // The untrained policy (same seeds) on the same evaluation trials.
  auto model = loadRobotModel(cfg.robot);
  ASSERT_TRUE(model.ok());
  Agent untrained(ReachEnv::stateSizeFor("extended", 13), 13, cfg.env.action_bound, cfg.learner);
  PolicyMeta meta;
  meta.state_layout = "extended";
  meta.hand = "right";
  EvalOptions eo;
  eo.trials = cfg.eval_trials;
  eo.seed = cfg.eval_seed;
  auto before = evaluatePolicy(untrained.exportPolicy(meta), *model, cfg.env, eo);
  ASSERT_TRUE(before.ok());

  auto summary = runTraining(cfg);
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_GE(summary->env_steps, 10000);
  const EvalReport& after = summary->final_eval;
  // The median: a few overshooting trials must not hide that most goals got much closer.
  EXPECT_LT(after.median_final_error, 0.7 * before->median_final_error)
      << "median before " << before->median_final_error << " after " << after.median_final_error << "; mean before "
      << before->mean_final_error << " after " << after.mean_final_error;
  EXPECT_GE(after.success_rate[0], before->success_rate[0] + 0.05)
      << "success at 1 cm before " << before->success_rate[0] << " after " << after.success_rate[0];
  EXPECT_TRUE(std::filesystem::exists(summary->policy_path));
  EXPECT_TRUE(loadPolicy(summary->policy_path, (*model)->fingerprint).ok());
  // One evaluation (the final one): it is the run's best so far, kept beside it.
  EXPECT_EQ(summary->best_env_steps, summary->env_steps);
  EXPECT_DOUBLE_EQ(summary->best_success, after.success_rate[0]);
  EXPECT_TRUE(loadPolicy(summary->best_policy_path, (*model)->fingerprint).ok());
}

}  // namespace
}  // namespace poise
