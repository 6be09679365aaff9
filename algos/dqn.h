#pragma once
// Batched DQN (the book's chapters 3 and 4; CleanRL's dqn.py semantics):
// N instances step in lockstep and fill one replay; every `train_every`
// environment steps after `learning_starts`, `gradient_steps` updates on
// sampled batches; the target network is copied (or Polyak-averaged) every
// `target_every` steps. Double DQN targets, a dueling head, n-step returns
// and prioritised replay are config keys.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "algos/algorithm.h"
#include "algos/env_pipeline.h"
#include "algos/optimizer.h"
#include "algos/q_network.h"
#include "algos/replay_loop.h"
#include "engine/config_fields.h"
#include "engine/replay.h"

namespace lockstep::algos {

struct DqnConfig {
  EnvConfig env;  // num_envs instances; the same [env] and [wrappers] keys as PPO's
  uint64_t total_steps = 500'000;  // environment steps over all instances
  uint64_t seed = 1;
  QNetSpec net;  // [net]: hidden, activation, init, dueling, stream_hidden
  OptimizerConfig optim = [] {
    OptimizerConfig o;
    o.lr = 2.5e-4;
    o.anneal_lr = false;
    o.adam_eps = 1e-8;  // torch.optim.Adam's default (CleanRL)
    o.max_grad_norm = 0;
    return o;
  }();
  // buffer, batch, warm-up, replay ratio, target step, discount (CleanRL's dqn.py)
  ReplayLoopConfig loop = dqn_loop();
  uint64_t target_every = 500;  // environment steps between target updates (loop.tau: how)
  std::string loss = "mse";     // mse (CleanRL) or huber (the book; delta 1)
  bool double_q = false;        // Double DQN: the online net picks, the target net values
  size_t n_step = 1;            // n-step returns (pending rows read from the replay lane)
  bool prioritized = false;     // prioritised replay
  // C51 (Bellemare et al.): a return distribution of `atoms` atoms on
  // [v_min, v_max] per action, trained by cross-entropy to the projected target.
  bool distributional = false;
  size_t atoms = 51;
  double v_min = -10, v_max = 10;
  double per_alpha = 0.6, per_beta = 0.4, per_beta_final = 1.0, per_eps = 1e-6;
  // Exploration: epsilon-greedy, linear from epsilon_start to epsilon_mid over
  // epsilon_decay_steps, then (the book's second piece) to epsilon_end over
  // epsilon_decay2_steps; with epsilon_decay2_steps = 0, start to end.
  double epsilon_start = 1.0, epsilon_mid = 0.1, epsilon_end = 0.05;
  uint64_t epsilon_decay_steps = 250'000;
  uint64_t epsilon_decay2_steps = 0;

  static ReplayLoopConfig dqn_loop() {
    ReplayLoopConfig l;
    l.buffer_size = 10'000;
    l.batch_size = 128;
    l.learning_starts = 10'000;
    l.train_every = 10;
    l.tau = 1.0;  // a hard copy
    return l;
  }
  double epsilon_at(uint64_t step) const;
  uint64_t planned_updates() const;  // gradient steps over the whole run
  uint64_t vector_steps_per_iteration() const {
    return algos::vector_steps_per_iteration(loop, env.num_envs);
  }
  uint64_t steps_per_iteration() const { return vector_steps_per_iteration() * env.num_envs; }
  uint64_t iterations() const {
    return (total_steps + steps_per_iteration() - 1) / steps_per_iteration();
  }
};

template <class V>
void visit_fields(V& v, DqnConfig& c) {
  using namespace config;
  visit_fields(v, c.env);
  v("total_steps", c.total_steps, "environment steps over all instances",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("seed", c.seed, "every random stream's seed");
  v("net.conv_filters", c.net.conv.filters,
    "convolutions (NHWC, VALID) on an image observation, first in the Q net: filters");
  v("net.conv_kernels", c.net.conv.kernels, "... each one's square kernel size");
  v("net.conv_strides", c.net.conv.strides, "... each one's stride");
  v("net.hidden", c.net.hidden, "the Q net's hidden layers (with dueling: the trunk)");
  v("net.activation", c.net.activation, "hidden activation",
    OneOf{"relu", "tanh", "elu", "sigmoid", "softplus", "identity"});
  v("net.init", c.net.init, "torch (nn.Linear's default), he (the book) or orthogonal",
    OneOf{"torch", "he", "orthogonal"});
  v("net.dueling", c.net.dueling, "dueling head: Q = V + A - mean A");
  v("net.stream_hidden", c.net.stream_hidden, "dueling: each stream's hidden layers");
  v("net.noisy", c.net.noisy, "noisy nets: factorised Gaussian noise on every linear layer");
  v("net.noisy_sigma0", c.net.noisy_sigma0, "noisy nets: sigma starts at sigma0 / sqrt(fan_in)",
    positive);
  visit_fields(v, c.optim, "dqn");
  visit_fields(v, c.loop, "dqn", false);
  v("dqn.target_every", c.target_every, "environment steps between target updates",
    between(1, static_cast<double>(uint64_t{1} << 40)));
  v("dqn.loss", c.loss, "mse, or huber (delta 1)", OneOf{"mse", "huber"});
  v("dqn.double_q", c.double_q, "Double DQN targets");
  v("dqn.n_step", c.n_step, "steps per return", between(1, 1000));
  v("dqn.prioritized", c.prioritized, "prioritised replay (sum tree)");
  v("dqn.distributional", c.distributional, "C51: a distribution of returns per action");
  v("dqn.atoms", c.atoms, "C51: atoms of the support", between(2, 1001));
  v("dqn.v_min", c.v_min, "C51: the support's lowest return");
  v("dqn.v_max", c.v_max, "C51: the support's highest return");
  v("dqn.per_alpha", c.per_alpha, "priority exponent", unit_interval);
  v("dqn.per_beta", c.per_beta, "importance-weight exponent at the start", unit_interval);
  v("dqn.per_beta_final", c.per_beta_final, "... annealed linearly to this", unit_interval);
  v("dqn.per_eps", c.per_eps, "added to |TD error| for a priority", positive);
  v("dqn.epsilon_start", c.epsilon_start, "exploration at the start", unit_interval);
  v("dqn.epsilon_mid", c.epsilon_mid, "after epsilon_decay_steps (two pieces)", unit_interval);
  v("dqn.epsilon_end", c.epsilon_end, "at the end of the decay", unit_interval);
  v("dqn.epsilon_decay_steps", c.epsilon_decay_steps, "the first piece's length (steps)",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("dqn.epsilon_decay2_steps", c.epsilon_decay2_steps,
    "the second piece's length; 0: one piece from start to end");
}

// What the declared checks cannot say, naming the key.
void validate(const DqnConfig& config);

// C51's projection (Bellemare et al. 2017, algorithm 1): row b's target
// distribution, next_probs[b] moved to R_b + discount_b z and split between
// the two nearest atoms of `support` (clipped to its ends).
void c51_project(std::span<const float> next_probs, std::span<const float> support,
                 std::span<const float> returns, std::span<const float> discounts,
                 std::span<float> target);
// Softmax of `atoms`-wide rows, and each action's expected value under it.
void softmax_rows(std::span<const float> logits, size_t atoms, std::span<float> probs);
void expected_values(std::span<const float> logits, std::span<const float> support,
                     std::span<float> values);

// The TD targets y_b = R_b + discount_b Q_target(s'_b, a'_b) of a batch
// (discount_b: gamma^n, or 0 after a termination), with a' the action of the
// largest Q_target(s'_b, .), or with Double DQN (`online_next`: the online
// net's Q(s'_b, .), else empty) the online net's largest.
void q_targets(std::span<const float> target_next, std::span<const float> online_next,
               size_t actions, std::span<const float> returns, std::span<const float> discounts,
               std::span<float> targets);

class DqnTrainer final : public Trainer {
 public:
  DqnTrainer(const DqnConfig& config, ThreadPool& pool);
  ~DqnTrainer() override;

  const EnvSpec& env_spec() const override { return env_.spec(); }
  bool more(uint64_t until_steps) const override;
  void iterate() override;
  uint64_t iteration() const override { return counters_[0]; }
  uint64_t steps() const override { return counters_[1]; }
  uint64_t planned_iterations() const override { return config_.iterations(); }
  uint64_t steps_per_iteration() const override { return config_.steps_per_iteration(); }
  uint64_t episodes_done() const override { return counters_[3]; }
  std::span<const EpisodeRecord> episodes() const override { return episodes_; }
  const std::vector<std::string>& metric_names() const override;
  std::span<const double> metrics() const override { return metrics_; }
  StateDigest digest() override { return digest_of(state_); }
  std::vector<BufferView> state() override { return state_; }
  Digest128 param_digest() const override { return online_.param_digest(); }
  const PhaseTimes& times() const override { return times_; }
  double network_flops_done() const override { return online_.flops_done() + target_.flops_done(); }
  const ReplayBuffer* replay() const override { return &replay_; }

 private:
  void act(uint64_t vector_step);
  void update();
  // One step's loss and d(loss)/d(output) into d_q_, td_ (per-sample error,
  // for priorities) and chosen_ (Q of the taken actions); returns the loss.
  double td_loss();
  double c51_loss();

  const DqnConfig config_;
  ThreadPool& pool_;
  OnPolicyEnv env_;  // the environment pipeline (wrappers; no normalisers here)
  QNetwork online_, target_;
  BlockOptimizer optimizer_;
  ReplayBuffer replay_;
  ReplayBatch batch_;
  // {iteration, environment steps, gradient steps, episodes}
  std::vector<uint64_t> counters_{0, 0, 0, 0};
  std::vector<BufferView> state_;
  std::vector<std::span<float>> params_, grads_;  // the online net's blocks
  // Scratch, preallocated.
  std::vector<uint8_t> obs_before_u8_;  // uint8 envs: the observation before the step
  std::vector<float> obs_before_, targets_, chosen_, d_q_, td_, online_next_;
  std::vector<float> support_, values_, probs_, target_probs_;  // C51
  std::vector<int32_t> actions_;
  std::vector<uint8_t> terminal_;  // terminated (or truncated, without bootstrap_truncated)
  std::vector<EpisodeRecord> episodes_;
  std::vector<double> metrics_;
  double loss_sum_ = 0, q_sum_ = 0, grad_norm_ = 0;
  uint64_t iteration_updates_ = 0;
  PhaseTimes times_;
};

std::unique_ptr<AlgorithmConfig> new_dqn_config();

}  // namespace lockstep::algos
