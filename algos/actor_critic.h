#pragma once
// What the on-policy algorithms (PPO, A2C) share: the actor-critic networks
// and their policy head, the environment pipeline with its normalisers, the
// rollout storage, rollout collection and GAE. Each algorithm file then holds
// only its config and its update.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "algos/train_log.h"
#include "engine/config_fields.h"
#include "engine/digest.h"
#include "engine/rng.h"
#include "engine/running_stats.h"
#include "engine/thread_pool.h"
#include "engine/wrappers.h"
#include "kernels/distributions.h"
#include "kernels/network.h"
#include "kernels/optim.h"

namespace lockstep::algos {

// [net]: the networks' shapes, initialisation and policy head.
struct NetConfig {
  // Shared hidden layers feeding both heads; empty: separate actor and critic
  // networks on the observation (CleanRL's default).
  std::vector<size_t> trunk;
  std::vector<size_t> actor_hidden{64, 64};  // after the trunk
  std::vector<size_t> critic_hidden{64, 64};
  std::string activation = "tanh";
  // "orthogonal" (CleanRL: hidden gain sqrt 2, output gains below) or
  // "xavier" (Glorot uniform, the book's nets; output gains below as well).
  std::string init = "orthogonal";
  double bias = 0.0;  // every layer's initial bias (the book: 0.05)
  double actor_out_gain = 0.01;
  double critic_out_gain = 1.0;
  double critic_out_uniform = 0.0;  // > 0: value-head weights U(-a, a) (the book's A2C: 3e-3)
  double actor_out_uniform = 0.0;   // > 0: policy-head weights U(-a, a) (the book's PPO: 3e-3)
  // "auto" (categorical for Discrete, gaussian for Box); "gaussian": the net
  // gives the mean, the log-std is a state-independent parameter (CleanRL);
  // "gaussian_sigma": the net gives mu = tanh(.) (clipped to +-(1 - 1e-6)) and
  // sigma = softplus(.) + sigma_offset (the book's PPO).
  std::string head = "auto";
  double init_log_std = 0.0;  // gaussian
  double sigma_offset = 0.1;  // gaussian_sigma
};

// The environment and its pipeline: [env], [wrappers] and the normalisers.
struct EnvConfig {
  std::string env_id = "CartPole-v1";
  size_t num_envs = 8;
  size_t shard_size = 256;        // env instances and samples per shard (never from --threads)
  std::string physics = "exact";  // or "fast"
  int max_episode_steps = -1;     // -1: the env's own limit
  int action_every = 1;           // wrappers.action_every
  double action_noise = 0.0;      // wrappers.action_noise
  bool clip_actions = false;      // wrappers.clip_actions (CleanRL's ClipAction)
  double reward_scale = 1.0;      // wrappers.reward_scale
  std::string reward_shaping = "none";
  // CleanRL's continuous-control normalisers (Gymnasium's NormalizeObservation
  // and NormalizeReward, then clipping); their statistics are training state.
  bool normalize_obs = false;
  bool normalize_reward = false;
  double obs_clip = 10.0;
  double reward_clip = 10.0;
  // Truncated episodes: add gamma * V(final observation) to the last reward
  // (true), or treat the time limit as termination (false: CleanRL).
  bool bootstrap_truncated = true;
};
// Every key of the environment pipeline, declared once (engine/config_fields.h).
template <class V>
void visit_fields(V& v, EnvConfig& c) {
  using namespace config;
  constexpr double kMaxCount = 1 << 24;
  v("env_id", c.env_id, "the environment (`lockstep envs` lists the ids)");
  v("num_envs", c.num_envs, "instances stepped in lockstep", between(1, kMaxCount));
  v("shard_size", c.shard_size,
    "instances and samples per shard: fixed by the config, never by --threads",
    between(1, kMaxCount));
  v("env.physics", c.physics, "exact: Gymnasium's bits; fast: vector sin/cos within a tolerance",
    OneOf{"exact", "fast"});
  v("env.max_episode_steps", c.max_episode_steps, "time limit; -1: the environment's own",
    at_least(-1));
  v("env.normalize_obs", c.normalize_obs, "Gymnasium's NormalizeObservation (training state)");
  v("env.normalize_reward", c.normalize_reward, "Gymnasium's NormalizeReward (training state)");
  v("env.obs_clip", c.obs_clip, "normalised observations are clipped to +-this", positive);
  v("env.reward_clip", c.reward_clip, "normalised rewards are clipped to +-this", positive);
  v("env.bootstrap_truncated", c.bootstrap_truncated,
    "add gamma V(final observation) at a time limit (false: CleanRL's termination)");
  v("wrappers.action_every", c.action_every, "hold each action for this many steps", at_least(1));
  v("wrappers.action_noise", c.action_noise, "the book's random-walk noise added to actions",
    non_negative);
  v("wrappers.clip_actions", c.clip_actions, "clip actions to the space (CleanRL's ClipAction)");
  v("wrappers.reward_scale", c.reward_scale, "training rewards are multiplied by this");
  v("wrappers.reward_shaping", c.reward_shaping, "none, or book_mountain_car (training only)");
}
// What the declared checks cannot say: fast physics, noise and clipping need
// the environment's kind; the shaping must exist. `env_id` must be registered.
void validate(const EnvConfig& config);

template <class V>
void visit_fields(V& v, NetConfig& c) {
  using namespace config;
  v("net.trunk", c.trunk, "shared hidden layers feeding both heads; []: separate networks");
  v("net.actor_hidden", c.actor_hidden, "the actor's hidden layers (after the trunk)");
  v("net.critic_hidden", c.critic_hidden, "the critic's hidden layers (after the trunk)");
  v("net.activation", c.activation,
    "hidden activation: identity, relu, tanh, elu, sigmoid or softplus");
  v("net.init", c.init, "orthogonal (CleanRL) or xavier (the book)", OneOf{"orthogonal", "xavier"});
  v("net.bias", c.bias, "every layer's initial bias (the book: 0.05)");
  v("net.actor_out_gain", c.actor_out_gain, "the policy head's init gain");
  v("net.critic_out_gain", c.critic_out_gain, "the value head's init gain");
  v("net.critic_out_uniform", c.critic_out_uniform, "> 0: value-head weights U(-a, a)",
    non_negative);
  v("net.actor_out_uniform", c.actor_out_uniform, "> 0: policy-head weights U(-a, a)",
    non_negative);
  v("net.head", c.head,
    "auto, categorical, gaussian (state-independent log-std) or gaussian_sigma (the book's)",
    OneOf{"auto", "categorical", "gaussian", "gaussian_sigma"});
  v("net.init_log_std", c.init_log_std, "gaussian: the initial log-std");
  v("net.sigma_offset", c.sigma_offset, "gaussian_sigma: sigma = softplus(.) + this");
}

enum class PolicyHead { Categorical, Gaussian, GaussianSigma };

class ActorCritic {
 public:
  ActorCritic(const NetConfig& config, const EnvSpec& spec, size_t max_batch, size_t shard_size,
              uint64_t seed);

  PolicyHead head() const { return head_; }
  bool discrete() const { return head_ == PolicyHead::Categorical; }
  size_t action_dim() const { return action_dim_; }  // 1 for discrete
  // Random words one sampled action consumes (the sampling stream's stride).
  size_t words_per_sample() const { return discrete() ? 2 : 4 * action_dim_; }

  // Actor and critic on a batch of observations (rows = samples). The input
  // is read in place: keep it until backward() is done.
  void forward(ThreadPool& pool, const float* obs, size_t batch);
  // The critic alone (clobbers the trunk's output, so no backward after it).
  void forward_value(ThreadPool& pool, const float* obs, size_t batch);
  // The actor alone, for acting (values() then stale; no backward after it).
  void forward_policy(ThreadPool& pool, const float* obs, size_t batch);
  // forward_policy in pieces, for a caller that samples each shard's rows in
  // the same parallel region: begin once, then the rows of each shard.
  void begin_policy(const float* obs, size_t batch);
  void policy_rows(size_t begin, size_t end);
  size_t max_batch() const { return max_batch_; }
  size_t shard_size() const { return shard_size_; }
  std::span<const float> values() const;  // batch, of the last forward

  // The policy head on row `row` of the last forward. Actions: one int32 per
  // row (Categorical) or action_dim() floats.
  template <class Action>
  float log_prob(size_t row, const Action* action) const;
  float entropy(size_t row) const;
  // Draws an action (deterministic: the mode) and returns its log-probability.
  template <class Action>
  float sample(size_t row, RngStream& rng, bool deterministic, Action* action) const;
  // The policy loss of one row: computes log_prob(action) and the entropy,
  // asks coefficients(log_prob, entropy) for the loss's derivatives with
  // respect to them, (d/d log_prob, d/d entropy), and writes the row's
  // policy-output gradient. Rows are independent, so shards may run them in
  // parallel; begin a batch with zero_policy_grads(batch).
  template <class Action, class Coefficients>
  void policy_loss_row(size_t row, const Action* action, Coefficients&& coefficients);
  void zero_policy_grads(size_t batch);
  std::span<float> value_grads() { return {d_value_.data(), batch_}; }

  // Gradients of every parameter block from the policy and value gradients
  // collected above.
  void backward(ThreadPool& pool);

  // Parameter blocks (trunk, actor, critic, log-std) and their gradients.
  std::vector<std::span<float>> param_blocks();
  std::vector<std::span<float>> grad_blocks();
  std::vector<BufferView> state_buffers();
  Digest128 param_digest() const;

 private:
  static constexpr size_t kMaxActions = 256;  // per-row scratch lives on the stack
  struct GaussianRow {
    float mean[kMaxActions], log_std[kMaxActions], std[kMaxActions];
  };
  const float* actor_out(size_t row) const { return actor_->output().data() + row * out_width_; }
  void gaussian_row(size_t row, GaussianRow& g) const;
  void begin_parts(const float* obs, size_t batch, bool policy, bool value);
  void part_rows(size_t begin, size_t end, bool policy, bool value);
  void forward_parts(ThreadPool& pool, const float* obs, size_t batch, bool policy, bool value);
  static constexpr float kMuLimit = 1.0f - 1e-6f;

  PolicyHead head_;
  size_t action_dim_, out_width_;
  float sigma_offset_;
  size_t max_batch_, shard_size_;
  std::unique_ptr<kernels::Network> trunk_, actor_, critic_;
  std::vector<float> log_std_, log_std_grad_;
  std::vector<float> d_log_std_rows_;  // max_batch x action_dim: summed in row order in backward
  std::vector<float> d_policy_, d_value_;  // max_batch x out_width, max_batch
  std::vector<float> d_trunk_;             // max_batch x trunk width
  size_t batch_ = 0;
};

// One optimiser over several parameter blocks (elementwise, so one instance
// per block is exactly the joint optimiser), with global-norm clipping across
// all blocks as torch.nn.utils.clip_grad_norm_ over model.parameters().
struct OptimizerConfig {
  std::string kind = "adam";  // adam, or rmsprop (torch style)
  double lr = 2.5e-4;
  double final_lr = 0.0;  // with anneal_lr
  bool anneal_lr = true;  // linear from lr to final_lr over the run (CleanRL)
  double adam_eps = 1e-5;
  double beta1 = 0.9, beta2 = 0.999;
  double rmsprop_alpha = 0.99, rmsprop_eps = 1e-5;
  double weight_decay = 0.0;   // L2 on the gradient (the book's 5e-4)
  double max_grad_norm = 0.5;  // <= 0: no clipping
};
template <class V>
void visit_fields(V& v, OptimizerConfig& c, const std::string& t) {
  using namespace config;
  v(t + ".optimizer", c.kind, "adam, or rmsprop (torch's)", OneOf{"adam", "rmsprop"});
  v(t + ".lr", c.lr, "step size", positive);
  v(t + ".final_lr", c.final_lr, "the step size at the end, with anneal_lr", non_negative);
  v(t + ".anneal_lr", c.anneal_lr, "linear from lr to final_lr over the run (CleanRL)");
  v(t + ".adam_eps", c.adam_eps, "Adam's epsilon", positive);
  v(t + ".beta1", c.beta1, "Adam's first-moment decay", fraction);
  v(t + ".beta2", c.beta2, "Adam's second-moment decay", fraction);
  v(t + ".rmsprop_alpha", c.rmsprop_alpha, "RMSprop's decay", fraction);
  v(t + ".rmsprop_eps", c.rmsprop_eps, "RMSprop's epsilon", positive);
  v(t + ".weight_decay", c.weight_decay, "L2 added to the gradient (the book's 5e-4)",
    non_negative);
  v(t + ".max_grad_norm", c.max_grad_norm, "global-norm clipping; <= 0: none");
}

class BlockOptimizer {
 public:
  BlockOptimizer(const OptimizerConfig& config, const std::vector<std::span<float>>& blocks,
                 uint64_t total_updates);
  // Clips (if configured) and steps; returns the gradient norm before clipping.
  double step(const std::vector<std::span<float>>& params,
              const std::vector<std::span<float>>& grads, uint64_t update);
  double lr_at(uint64_t update) const { return schedule_.at(update); }
  std::vector<BufferView> state_buffers();

 private:
  OptimizerConfig config_;
  kernels::LrSchedule schedule_;
  std::vector<kernels::Adam> adam_;
  std::vector<kernels::RmsProp> rmsprop_;
};

// T steps x N instances, time-major: index [t * N + i].
struct Rollout {
  size_t steps = 0, envs = 0, obs_dim = 0, action_dim = 0;
  std::vector<float> obs;            // as the policy saw them (normalised)
  std::vector<int32_t> int_actions;  // discrete: [T][N]
  std::vector<float> float_actions;  // continuous: [T][N][action_dim]
  std::vector<float> log_probs;      // of the executed actions, at collection
  std::vector<float> values;         // V(obs) at collection
  std::vector<float> rewards;        // training rewards (+ gamma V(final) where bootstrapped)
  std::vector<uint8_t> dones;        // the episode ended at this step
  std::vector<float> last_values;    // [N]: V of the observation after the last step
  std::vector<float> advantages, returns;
  Rollout(size_t steps, size_t envs, size_t obs_dim, size_t action_dim, bool discrete);
};

// GAE(gamma, lambda) per instance, backwards in time; returns = A + V.
// lambda = 1 gives n-step discounted returns bootstrapped from last_values.
void compute_gae(Rollout& rollout, double gamma, double lambda, ThreadPool& pool,
                 size_t shard_size);

// The environment, its wrappers and normalisers, and the current observation.
class OnPolicyEnv {
 public:
  OnPolicyEnv(const EnvConfig& config, ThreadPool& pool, uint64_t seed, bool training);
  const EnvSpec& spec() const { return env_->spec(); }
  size_t num_envs() const { return env_->num_envs(); }
  void reset();
  // Collects rollout.steps steps with the policy; `first_step` numbers the
  // environment steps taken so far (the sampling streams' position). Finished
  // episodes are appended to `episodes`.
  void collect(ThreadPool& pool, ActorCritic& agent, Rollout& rollout, uint64_t first_step,
               double gamma, std::vector<EpisodeRecord>& episodes, PhaseTimes& times);
  // One step of the policy without learning (evaluation): forward, sample (or
  // the mode), step; finished episodes are appended. Sampling streams:
  // (seed, Evaluation, instance) at vector_step.
  void act(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step, bool deterministic,
           std::vector<EpisodeRecord>& episodes);
  // Draws the agent's actions for the current observations into `int_actions`
  // or `float_actions` (sized for this env), without stepping.
  void draw_actions(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step, bool deterministic,
                    std::span<int32_t> int_actions, std::span<float> float_actions);
  // Steps with given actions and observes the result (no learning).
  void step(std::span<const int32_t> actions);
  void step(std::span<const float> actions);
  std::vector<BufferView> state_buffers();
  // Observation statistics, for evaluation with a frozen copy.
  RunningMeanStd& obs_stats() { return obs_stats_; }
  WrappedVectorEnv& env() { return *env_; }
  std::span<const float> observations() const { return obs_; }  // normalised current obs

 private:
  void observe(std::span<const float> raw, bool update_stats);

  EnvConfig config_;
  uint64_t seed_;
  bool training_;
  std::unique_ptr<WrappedVectorEnv> env_;
  RunningMeanStd obs_stats_, return_stats_;
  std::vector<double> discounted_return_;  // NormalizeReward's running return per instance
  std::vector<float> obs_;                 // N x obs_dim, normalised
  std::vector<float> final_obs_;           // scratch: bootstrapped final observations
  std::vector<uint32_t> final_rows_;
  std::vector<int32_t> int_actions_;
  std::vector<float> float_actions_;
};

template <class Action, class Coefficients>
void ActorCritic::policy_loss_row(size_t row, const Action* action, Coefficients&& coefficients) {
  float* d = &d_policy_[row * out_width_];
  if constexpr (std::is_same_v<Action, int32_t>) {
    // log_softmax as kernels::log_softmax computes it (the same log-probs as
    // sample()), keeping the exponentials for the probabilities.
    float lp[kMaxActions], p[kMaxActions];
    const float* z = actor_out(row);
    float m = z[0];
    for (size_t j = 1; j < out_width_; ++j) m = std::max(m, z[j]);
    float sum = 0.0f;
    for (size_t j = 0; j < out_width_; ++j) sum += (p[j] = std::exp(z[j] - m));
    const float log_sum = std::log(sum);
    float h = 0.0f;
    for (size_t j = 0; j < out_width_; ++j) {
      lp[j] = (z[j] - m) - log_sum;
      p[j] /= sum;
      h -= p[j] * lp[j];
    }
    const auto [c_log_prob, c_entropy] = coefficients(lp[static_cast<size_t>(*action)], h);
    // d log p(a) / d z_j = [j = a] - p_j;  d H / d z_j = -p_j (log p_j + H)
    for (size_t j = 0; j < out_width_; ++j)
      d[j] = c_log_prob * ((j == static_cast<size_t>(*action) ? 1.0f : 0.0f) - p[j]) -
             c_entropy * p[j] * (lp[j] + h);
  } else {
    GaussianRow g;
    gaussian_row(row, g);
    // The same formulas as sample(), so a fresh policy's ratio is exactly 1.
    const auto [c_log_prob, c_entropy] =
        coefficients(kernels::gaussian_log_prob(g.mean, g.log_std, action, action_dim_),
                     kernels::gaussian_entropy(g.log_std, action_dim_));
    const float* out = actor_out(row);
    for (size_t k = 0; k < action_dim_; ++k) {
      const float inv_std = 1.0f / g.std[k];
      const float z = (action[k] - g.mean[k]) * inv_std;
      const float d_mean = c_log_prob * z * inv_std;  // d log p / d mu = z / sigma
      const float d_log_std = c_log_prob * (z * z - 1.0f) + c_entropy;  // d log p / d log sigma
      if (head_ == PolicyHead::Gaussian) {
        d[k] = d_mean;
        d_log_std_rows_[row * action_dim_ + k] = d_log_std;
      } else {
        const float t = std::tanh(out[k]);
        d[k] = std::fabs(t) < kMuLimit ? d_mean * (1.0f - t * t) : 0.0f;  // the clip: no gradient
        const float pre = out[action_dim_ + k];  // sigma = softplus(pre) + offset
        d[action_dim_ + k] = d_log_std * inv_std / (1.0f + std::exp(-pre));
      }
    }
  }
}

// What the PPO and A2C configs share: the top level, [env], [wrappers], [net]
// and the common keys of the algorithm's table.
struct OnPolicyConfig {
  EnvConfig env;
  NetConfig net;
  OptimizerConfig optim;           // in the algorithm's table: lr, anneal_lr, ...
  uint64_t total_steps = 500'000;  // environment steps over all instances
  // > 0: also stop after the update in which this many training episodes
  // have ended (the book's budgets are counted in episodes).
  uint64_t total_episodes = 0;
  uint64_t seed = 1;
  size_t rollout_steps = 128;  // T: steps per instance per update
  double gamma = 0.99;
  double gae_lambda = 0.95;  // 1: n-step discounted returns
  double vf_coef = 0.5;      // weight of 0.5 (V - R)^2
  double ent_coef = 0.01;    // entropy bonus
  bool norm_adv = true;      // normalise advantages (PPO: per minibatch)
  uint64_t steps_per_update() const { return rollout_steps * env.num_envs; }
};

// The keys PPO and A2C share; `t` is the algorithm's table ("ppo", "a2c").
template <class V>
void visit_fields(V& v, OnPolicyConfig& c, const std::string& t) {
  using namespace config;
  visit_fields(v, c.env);
  v("total_steps", c.total_steps, "environment steps over all instances",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("total_episodes", c.total_episodes,
    "> 0: also stop after the update in which this many episodes ended");
  v("seed", c.seed, "every random stream's seed");
  visit_fields(v, c.net);
  visit_fields(v, c.optim, t);
  v(t + ".rollout_steps", c.rollout_steps, "steps per instance per update", between(1, 1 << 24));
  v(t + ".gamma", c.gamma, "discount", unit_interval);
  v(t + ".gae_lambda", c.gae_lambda, "GAE's lambda; 1: n-step returns", unit_interval);
  v(t + ".vf_coef", c.vf_coef, "weight of the value loss 0.5 (V - R)^2", non_negative);
  v(t + ".ent_coef", c.ent_coef, "entropy bonus", non_negative);
  v(t + ".norm_adv", c.norm_adv, "normalise advantages (PPO: per minibatch)");
}
// What the declared checks (visit_fields) cannot say, naming the key
// (`table`: "ppo" or "a2c"): layer shapes, total_steps against one rollout,
// the environment's kind, and buffers that would not fit this machine's
// memory (`max_batch`: the samples of one gradient step; 0: the whole rollout).
void validate(const OnPolicyConfig& config, const std::string& table, uint64_t max_batch = 0);

// (x - mean) / (std + 1e-8) with torch's unbiased std, as CleanRL, in double.
void normalize_advantages(float* values, size_t n);

// The state of an on-policy run and the half of each update that PPO and A2C
// share: collect a rollout with the current policy, then its advantages.
struct OnPolicyRun {
  OnPolicyRun(const OnPolicyConfig& config, ThreadPool& pool, size_t max_batch);
  // Another update to run before total_steps (or until_steps, if non-zero)
  // and total_episodes (if non-zero)?
  bool more(uint64_t until_steps) const;
  // T steps on N instances, then GAE; `episodes` holds the episodes that ended.
  void collect();
  // Counts the update; its stats with the update number, steps and state digest.
  UpdateStats count(UpdateStats stats);
  uint64_t update() const { return counters[0]; }  // updates done
  uint64_t steps() const { return counters[1]; }   // environment steps done
  uint64_t episodes_done() const { return counters[2]; }
  // Everything needed to continue exactly: parameters, optimiser, environments,
  // normalisers, counters.
  std::vector<BufferView> state_buffers();
  // Its digest, whole and by part (each buffer's StatePart tag).
  StateDigest state_digest();

  const OnPolicyConfig config;
  ThreadPool& pool;
  const uint64_t total_updates;
  OnPolicyEnv env;
  ActorCritic agent;
  BlockOptimizer optimizer;
  Rollout rollout;
  std::vector<std::span<float>> params, grads;  // the agent's blocks
  std::vector<EpisodeRecord> episodes;          // of the current update
  PhaseTimes times;
  std::vector<uint64_t> counters{0, 0, 0};  // {update, steps, episodes}: a buffer, for checkpoints

 private:
  std::vector<BufferView> digest_views_;
};

// Builds the wrapper options of a config (reward shaping only when training).
WrapperOptions wrapper_options(const EnvConfig& config, uint64_t seed, bool training);

}  // namespace lockstep::algos
