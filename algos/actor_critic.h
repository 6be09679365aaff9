#pragma once
// The actor-critic networks of the on-policy learners and their policy heads:
// categorical, diagonal Gaussian with a state-independent log-std, and the
// book's tanh-mean / softplus-sigma head; acting, log-probs, entropy and the
// policy loss's gradient row by row.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/config_fields.h"
#include "engine/digest.h"
#include "engine/rng.h"
#include "engine/spaces.h"
#include "engine/state.h"
#include "engine/thread_pool.h"
#include "kernels/distributions.h"
#include "kernels/network.h"

namespace lockstep::algos {

// [net]: the networks' shapes, initialisation and policy head.
struct NetConfig {
  // Convolutions on an image observation (MinAtar's grids), the first layers
  // of the shared trunk.
  kernels::ConvStack conv;
  // Shared hidden layers feeding both heads; empty (and no convolutions):
  // separate actor and critic networks on the observation (CleanRL's default).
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
  // sigma = softplus(.) + sigma_offset (the book's PPO); "gsde": generalised
  // state-dependent exploration (Raffin et al. 2021, SB3's use_sde with
  // full_std): the noise is phi(s) E, phi the actor's last hidden layer
  // (no gradient flows into it through the noise) and E a latent x actions
  // matrix drawn from N(0, exp(log_std)^2) every gsde_sample_every steps, so
  // sigma_k(s) = sqrt(sum_j phi_j^2 exp(2 log_std_jk) + 1e-6).
  std::string head = "auto";
  double init_log_std = 0.0;     // gaussian, gsde
  double sigma_offset = 0.1;     // gaussian_sigma
  size_t gsde_sample_every = 4;  // gsde: steps an exploration matrix is held (RL Zoo's 4)
};

template <class V>
void visit_fields(V& v, NetConfig& c) {
  using namespace config;
  v("net.conv_filters", c.conv.filters,
    "convolutions (NHWC, VALID) on an image observation, first in the shared trunk: filters");
  v("net.conv_kernels", c.conv.kernels, "... each one's square kernel size");
  v("net.conv_strides", c.conv.strides, "... each one's stride");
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
    "auto, categorical, gaussian (state-independent log-std), gaussian_sigma (the book's) or "
    "gsde (state-dependent exploration)",
    OneOf{"auto", "categorical", "gaussian", "gaussian_sigma", "gsde"});
  v("net.init_log_std", c.init_log_std, "gaussian, gsde: the initial log-std");
  v("net.sigma_offset", c.sigma_offset, "gaussian_sigma: sigma = softplus(.) + this");
  v("net.gsde_sample_every", c.gsde_sample_every,
    "gsde: steps each instance holds its exploration matrix", between(1, 1 << 30));
}

enum class PolicyHead { Categorical, Gaussian, GaussianSigma, Gsde };

class ActorCritic {
 public:
  ActorCritic(const NetConfig& config, const EnvSpec& spec, size_t max_batch, size_t shard_size,
              uint64_t seed);

  PolicyHead head() const { return head_; }
  bool discrete() const { return head_ == PolicyHead::Categorical; }
  size_t action_dim() const { return action_dim_; }  // 1 for discrete
  // Random words one sampled action consumes (the sampling stream's stride;
  // gsde: one exploration matrix).
  size_t words_per_sample() const {
    return discrete() ? 2 : 4 * action_dim_ * (head_ == PolicyHead::Gsde ? latent_ : 1);
  }
  // Where an instance's sampling stream starts for its vector_step-th action:
  // a fresh stretch every step, or (gsde) one per gsde_sample_every steps, so
  // the exploration matrix is redrawn from the same words within a stretch.
  uint64_t sample_position(uint64_t vector_step) const {
    const uint64_t draw = head_ == PolicyHead::Gsde ? vector_step / gsde_every_ : vector_step;
    return draw * words_per_sample();
  }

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

  // Multiply-adds x 2 per sample of a pass through the policy and/or the
  // value network (with a trunk, once through it): the forward alone, or
  // forward and backward (bench train's GFLOP/s).
  double flops_per_sample(bool policy, bool value, bool with_backward) const;
  // The networks' count of every pass run so far (Network::flops_done).
  double flops_done() const;

  // Parameter blocks (trunk, actor, critic, log-std) and their gradients.
  std::vector<std::span<float>> param_blocks();
  std::vector<std::span<float>> grad_blocks();
  // The critic's own block and its gradient (TRPO fits it alone).
  std::span<float> critic_params() { return critic_->params(); }
  std::span<float> critic_grads() { return critic_->grads(); }
  // critic_grads() from value_grads() of the last forward_value (no trunk).
  void value_backward(ThreadPool& pool);

  // --- The policy on its own, for TRPO's natural gradient. Separate networks
  // only (with a trunk, the policy's parameters would also be the critic's).
  // The policy's parameter vector: the actor's parameters, then the log-std
  // (Gaussian head).
  bool has_trunk() const { return trunk_ != nullptr; }
  size_t policy_param_count() const { return actor_->num_params() + log_std_.size(); }
  void get_policy_params(std::span<float> out) const;
  void set_policy_params(std::span<const float> in);
  // grad = d(loss)/d(policy parameters) from the rows policy_loss_row wrote
  // since zero_policy_grads (the critic's gradient is not formed).
  void policy_backward(ThreadPool& pool, std::span<float> grad);
  // The policy's distribution on row `row` of the last forward, as
  // distribution_width() floats: the logits (categorical) or the means, then
  // the log-stds (every Gaussian head).
  size_t distribution_width() const { return discrete() ? out_width_ : 2 * action_dim_; }
  void distribution(size_t row, float* out) const;
  // KL(old || current) on row `row` of the last forward; `old` as distribution() wrote it.
  float kl_from(size_t row, const float* old) const;
  std::span<const float> log_std() const { return log_std_; }
  // out = F v, F the Fisher matrix of the policy on the last forward's batch:
  // the Hessian of the mean KL(current || new) at new = current. Exact, as
  // J^T H J v: a forward-mode product of the actor (J v), the KL's closed-form
  // Hessian in output space per row (H), and a backward pass (J^T).
  void fisher_vector_product(ThreadPool& pool, std::span<const float> v, std::span<float> out);
  std::vector<BufferView> state_buffers();
  Digest128 param_digest() const;

 private:
  static constexpr size_t kMaxActions = 256;  // per-row scratch lives on the stack
  struct GaussianRow {
    float mean[kMaxActions], log_std[kMaxActions], std[kMaxActions];
  };
  const float* actor_out(size_t row) const { return actor_->output().data() + row * out_width_; }
  void gaussian_row(size_t row, GaussianRow& g) const;
  // gsde's features: the actor's last hidden layer on `row` (latent_ floats).
  const float* features(size_t row) const {
    return actor_->layer_output(actor_->spec().layers.size() - 2).data() + row * latent_;
  }
  // d log sigma_k / d log_std_jk on `row` (gsde): phi_j^2 S_jk^2 / sigma_k^2.
  float gsde_weight(const float* phi, size_t j, size_t k, const GaussianRow& g) const {
    const float s = std::exp(log_std_[j * action_dim_ + k]);
    return phi[j] * phi[j] * s * s / (g.std[k] * g.std[k]);
  }
  void actor_backward(ThreadPool& pool);  // actor_->grads() from d_policy_
  // The log-std parameters' gradient from the rows' d loss / d log sigma, in row order.
  void log_std_gradient(float* grad) const;
  void begin_parts(const float* obs, size_t batch, bool policy, bool value);
  void part_rows(size_t begin, size_t end, bool policy, bool value);
  void forward_parts(ThreadPool& pool, const float* obs, size_t batch, bool policy, bool value);
  static constexpr float kMuLimit = 1.0f - 1e-6f;

  PolicyHead head_;
  size_t action_dim_, out_width_;
  size_t latent_ = 0, gsde_every_ = 1;  // gsde: features per row, steps per exploration matrix
  float sigma_offset_;
  size_t max_batch_, shard_size_;
  std::unique_ptr<kernels::Network> trunk_, actor_, critic_;
  std::vector<float> log_std_, log_std_grad_;
  std::vector<float> d_log_std_rows_;  // max_batch x action_dim: summed in row order in backward
  std::vector<float> d_policy_, d_value_;  // max_batch x out_width, max_batch
  std::vector<float> d_trunk_;             // max_batch x trunk width
  std::vector<float> tangent_;             // max_batch x out_width: J v (Fisher products)
  size_t batch_ = 0;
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
      if (head_ == PolicyHead::Gaussian || head_ == PolicyHead::Gsde) {
        d[k] = d_mean;  // gsde: the features get no gradient through sigma (SB3's)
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

}  // namespace lockstep::algos
