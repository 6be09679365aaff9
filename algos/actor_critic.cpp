#include "algos/actor_critic.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "engine/error.h"
#include "kernels/distributions.h"
#include "kernels/params.h"

namespace lockstep::algos {

namespace {

float softplus(float x) {
  return x > 20.0f ? x : std::log1p(std::exp(x));
}

void get_flat(std::span<const float> block, std::span<float> flat, size_t offset) {
  std::copy(block.begin(), block.end(), flat.begin() + static_cast<std::ptrdiff_t>(offset));
}

}  // namespace

// --- ActorCritic ---------------------------------------------------------------------------

ActorCritic::ActorCritic(const NetConfig& c, const EnvSpec& spec, size_t max_batch,
                         size_t shard_size, uint64_t seed)
    : sigma_offset_(static_cast<float>(c.sigma_offset)),
      max_batch_(max_batch),
      shard_size_(shard_size) {
  const bool discrete_env = spec.action_space.is_discrete();
  if (c.head == "auto")
    head_ = discrete_env ? PolicyHead::Categorical : PolicyHead::Gaussian;
  else if (c.head == "categorical")
    head_ = PolicyHead::Categorical;
  else if (c.head == "gaussian")
    head_ = PolicyHead::Gaussian;
  else if (c.head == "gaussian_sigma")
    head_ = PolicyHead::GaussianSigma;
  else if (c.head == "gsde")
    head_ = PolicyHead::Gsde;
  else
    throw InputError(
        "key 'net.head' must be auto, categorical, gaussian, gaussian_sigma or gsde, got \"" +
        c.head + "\"");
  if (head_ == PolicyHead::Gsde && c.actor_hidden.empty())
    throw InputError(
        "key 'net.actor_hidden': gsde draws its noise from the actor's last hidden layer, and "
        "there is none");
  if (discrete_env && head_ != PolicyHead::Categorical)
    throw InputError("key 'net.head': a Gaussian policy needs continuous actions; " + spec.id +
                     " has " + spec.action_space.describe());
  if (!discrete_env && head_ == PolicyHead::Categorical)
    throw InputError("key 'net.head': a categorical policy needs discrete actions; " + spec.id +
                     " has " + spec.action_space.describe());
  if (c.init != "orthogonal" && c.init != "xavier")
    throw InputError("key 'net.init' must be \"orthogonal\" or \"xavier\", got \"" + c.init + "\"");
  if (spec.action_space.flat_size() > kMaxActions ||
      (discrete_env && spec.action_space.n > static_cast<int64_t>(kMaxActions)))
    throw InputError(spec.id + ": more than 256 actions or action dimensions");
  if (c.critic_out_uniform < 0) throw InputError("key 'net.critic_out_uniform' must be >= 0");
  if (c.actor_out_uniform < 0) throw InputError("key 'net.actor_out_uniform' must be >= 0");
  if (c.actor_hidden.empty() && c.trunk.empty() && c.conv.empty())
    throw InputError("key 'net.actor_hidden': the actor needs a hidden layer (or a trunk)");
  for (const auto* sizes : {&c.trunk, &c.actor_hidden, &c.critic_hidden})
    for (size_t units : *sizes)
      if (units == 0) throw InputError("key 'net': a hidden layer of 0 units");

  action_dim_ = discrete_env ? 1 : spec.action_space.flat_size();
  out_width_ = discrete_env                         ? static_cast<size_t>(spec.action_space.n)
               : head_ == PolicyHead::GaussianSigma ? 2 * action_dim_
                                                    : action_dim_;
  const kernels::Activation act = kernels::parse_activation(c.activation);
  const bool orthogonal = c.init == "orthogonal";
  const auto weights = [&](float gain) {
    return kernels::InitSpec{orthogonal ? kernels::Init::Orthogonal : kernels::Init::XavierUniform,
                             gain, 0.0f, 0.0f};
  };
  const kernels::InitSpec bias{kernels::Init::Constant, 1.0f, static_cast<float>(c.bias), 0.0f};
  const float hidden_gain = orthogonal ? std::sqrt(2.0f) : 1.0f;
  auto build = [&](const char* name, size_t inputs, const std::vector<size_t>& hidden,
                   size_t outputs, float out_gain, bool has_output) {
    kernels::NetSpec net;
    net.name = name;
    net.input_shape = {inputs};
    for (size_t units : hidden) net.layers.push_back(kernels::dense(units, act));
    if (has_output) net.layers.push_back(kernels::dense(outputs, kernels::Activation::Identity));
    for (auto& layer : net.layers) {
      layer.weight_init = weights(hidden_gain);
      layer.bias_init = bias;
    }
    if (has_output) net.layers.back().weight_init = weights(out_gain);
    return std::make_unique<kernels::Network>(std::move(net), max_batch, shard_size, seed);
  };
  const size_t obs_dim = spec.observation_space.flat_size();
  size_t features = obs_dim;
  c.conv.validate(spec.observation_space.shape, spec.id);
  if (!c.conv.empty()) {
    // The trunk starts with the convolutions on the observation's image.
    kernels::NetSpec net;
    net.name = "trunk";
    net.input_shape = spec.observation_space.shape;
    for (size_t l = 0; l < c.conv.filters.size(); ++l)
      net.layers.push_back(
          kernels::conv2d(c.conv.filters[l], c.conv.kernels[l], c.conv.strides[l], act));
    for (size_t units : c.trunk) net.layers.push_back(kernels::dense(units, act));
    for (auto& layer : net.layers) {
      layer.weight_init = weights(hidden_gain);
      layer.bias_init = bias;
    }
    trunk_ = std::make_unique<kernels::Network>(std::move(net), max_batch, shard_size, seed);
    features = trunk_->output_size();
    d_trunk_.resize(max_batch * features);
  } else if (!c.trunk.empty()) {
    trunk_ = build("trunk", obs_dim, c.trunk, 0, 1.0f, false);
    features = c.trunk.back();
    d_trunk_.resize(max_batch * features);
  }
  actor_ = build("actor", features, c.actor_hidden, out_width_,
                 static_cast<float>(c.actor_out_gain), true);
  critic_ =
      build("critic", features, c.critic_hidden, 1, static_cast<float>(c.critic_out_gain), true);
  // Output weights re-drawn from U(-a, a) (the book's nets: a = 3e-3), each
  // head with its own stream.
  const auto output_uniform = [&](kernels::Network& net, const std::vector<size_t>& hidden,
                                  const char* stream, double a) {
    if (a <= 0) return;
    const size_t last = net.spec().layers.size() - 1, outputs = net.spec().layers.back().units;
    const size_t fan_in = hidden.empty() ? features : hidden.back();
    RngStream rng = kernels::init_stream(seed, stream, 0, 0);
    const auto bound = static_cast<float>(a);
    kernels::initialise(net.params().subspan(net.weight_offset(last), fan_in * outputs), fan_in,
                        outputs, kernels::InitSpec{kernels::Init::Uniform, 1.0f, -bound, bound},
                        rng);
  };
  output_uniform(*critic_, c.critic_hidden, "critic_out_uniform", c.critic_out_uniform);
  output_uniform(*actor_, c.actor_hidden, "actor_out_uniform", c.actor_out_uniform);
  if (head_ == PolicyHead::Gaussian || head_ == PolicyHead::Gsde) {
    // gsde: a latent x actions matrix; gaussian: one per action.
    latent_ = head_ == PolicyHead::Gsde ? c.actor_hidden.back() : 1;
    gsde_every_ = std::max<size_t>(c.gsde_sample_every, 1);
    log_std_.assign(latent_ * action_dim_, static_cast<float>(c.init_log_std));
    log_std_grad_.assign(log_std_.size(), 0.0f);
    d_log_std_rows_.assign(max_batch * action_dim_, 0.0f);
  }
  d_policy_.resize(max_batch * out_width_);
  d_value_.resize(max_batch);
  tangent_.resize(max_batch * out_width_);
}

// The trunk, actor and critic of a shard run one after the other in the same
// shard (rows are independent): one parallel region per pass, not three.
void ActorCritic::begin_parts(const float* obs, size_t batch, bool policy, bool value) {
  batch_ = batch;
  const float* features = obs;
  if (trunk_) {
    trunk_->begin_forward(obs, batch);
    features = trunk_->output().data();
  }
  if (policy) actor_->begin_forward(features, batch);
  if (value) critic_->begin_forward(features, batch);
}

void ActorCritic::part_rows(size_t begin, size_t end, bool policy, bool value) {
  if (trunk_) trunk_->forward_rows(begin, end);
  if (policy) actor_->forward_rows(begin, end);
  if (value) critic_->forward_rows(begin, end);
}

void ActorCritic::forward_parts(ThreadPool& pool, const float* obs, size_t batch, bool policy,
                                bool value) {
  begin_parts(obs, batch, policy, value);
  pool.for_each_shard(batch, shard_size_, [&](size_t, size_t begin, size_t end) {
    part_rows(begin, end, policy, value);
  });
}

void ActorCritic::forward(ThreadPool& pool, const float* obs, size_t batch) {
  forward_parts(pool, obs, batch, true, true);
}
void ActorCritic::forward_value(ThreadPool& pool, const float* obs, size_t batch) {
  forward_parts(pool, obs, batch, false, true);
}
void ActorCritic::forward_policy(ThreadPool& pool, const float* obs, size_t batch) {
  forward_parts(pool, obs, batch, true, false);
}

void ActorCritic::begin_policy(const float* obs, size_t batch) {
  begin_parts(obs, batch, true, false);
}
void ActorCritic::policy_rows(size_t begin, size_t end) {
  part_rows(begin, end, true, false);
}

std::span<const float> ActorCritic::values() const {
  return critic_->output();
}

void ActorCritic::gaussian_row(size_t row, GaussianRow& g) const {
  const float* out = actor_out(row);
  if (head_ == PolicyHead::Gsde) {
    const float* phi = features(row);
    for (size_t k = 0; k < action_dim_; ++k) {
      float variance = 1e-6f;  // SB3's epsilon
      for (size_t j = 0; j < latent_; ++j) {
        const float s = std::exp(log_std_[j * action_dim_ + k]);
        variance += phi[j] * phi[j] * s * s;
      }
      g.mean[k] = out[k];
      g.std[k] = std::sqrt(variance);
      g.log_std[k] = std::log(g.std[k]);
    }
    return;
  }
  for (size_t k = 0; k < action_dim_; ++k) {
    if (head_ == PolicyHead::Gaussian) {
      g.mean[k] = out[k];
      g.log_std[k] = log_std_[k];
      g.std[k] = std::exp(g.log_std[k]);
    } else {
      g.mean[k] = std::clamp(std::tanh(out[k]), -kMuLimit, kMuLimit);
      g.std[k] = softplus(out[action_dim_ + k]) + sigma_offset_;
      g.log_std[k] = std::log(g.std[k]);
    }
  }
}

template <>
float ActorCritic::log_prob<int32_t>(size_t row, const int32_t* action) const {
  float lp[kMaxActions];
  kernels::log_softmax(actor_out(row), out_width_, lp);
  return lp[static_cast<size_t>(*action)];
}

template <>
float ActorCritic::log_prob<float>(size_t row, const float* action) const {
  GaussianRow g;
  gaussian_row(row, g);
  return kernels::gaussian_log_prob(g.mean, g.log_std, action, action_dim_);
}

float ActorCritic::entropy(size_t row) const {
  if (discrete()) {
    float lp[kMaxActions];
    kernels::log_softmax(actor_out(row), out_width_, lp);
    return kernels::categorical_entropy(lp, out_width_);
  }
  GaussianRow g;
  gaussian_row(row, g);
  return kernels::gaussian_entropy(g.log_std, action_dim_);
}

template <>
float ActorCritic::sample<int32_t>(size_t row, RngStream& rng, bool deterministic,
                                   int32_t* action) const {
  float lp[kMaxActions];
  kernels::log_softmax(actor_out(row), out_width_, lp);
  const double u = rng.uniform_double();
  const size_t a = deterministic ? static_cast<size_t>(std::max_element(lp, lp + out_width_) - lp)
                                 : kernels::categorical_sample(lp, out_width_, u);
  *action = static_cast<int32_t>(a);
  return lp[a];
}

template <>
float ActorCritic::sample<float>(size_t row, RngStream& rng, bool deterministic,
                                 float* action) const {
  GaussianRow g;
  gaussian_row(row, g);
  if (head_ == PolicyHead::Gsde) {
    // noise = phi E, E_jk = exp(log_std_jk) eps_jk: the stream sits at the
    // stretch's start (sample_position), so every step of a stretch reads
    // the same eps.
    float noise[kMaxActions] = {};
    const float* phi = features(row);
    for (size_t j = 0; j < latent_; ++j)
      for (size_t k = 0; k < action_dim_; ++k)
        noise[k] += phi[j] * std::exp(log_std_[j * action_dim_ + k]) * rng.normal_float();
    for (size_t k = 0; k < action_dim_; ++k)
      action[k] = deterministic ? g.mean[k] : g.mean[k] + noise[k];
  } else {
    for (size_t k = 0; k < action_dim_; ++k) {
      const float noise = rng.normal_float();
      action[k] = deterministic ? g.mean[k] : g.mean[k] + g.std[k] * noise;
    }
  }
  return kernels::gaussian_log_prob(g.mean, g.log_std, action, action_dim_);
}

void ActorCritic::zero_policy_grads(size_t batch) {
  batch_ = batch;
  std::fill_n(d_policy_.begin(), batch * out_width_, 0.0f);
  std::fill_n(d_value_.begin(), batch, 0.0f);
  std::fill_n(d_log_std_rows_.begin(), std::min(d_log_std_rows_.size(), batch * action_dim_), 0.0f);
}

void ActorCritic::log_std_gradient(float* grad) const {
  // Row order: the same sums for any thread count.
  std::fill_n(grad, log_std_.size(), 0.0f);
  if (head_ == PolicyHead::Gaussian) {
    for (size_t r = 0; r < batch_; ++r)
      for (size_t k = 0; k < action_dim_; ++k) grad[k] += d_log_std_rows_[r * action_dim_ + k];
    return;
  }
  // gsde: d/d log_std_jk = sum_r d/d log sigma_rk x phi_rj^2 S_jk^2 / sigma_rk^2.
  GaussianRow g;
  for (size_t r = 0; r < batch_; ++r) {
    gaussian_row(r, g);
    const float* phi = features(r);
    for (size_t j = 0; j < latent_; ++j)
      for (size_t k = 0; k < action_dim_; ++k)
        grad[j * action_dim_ + k] +=
            d_log_std_rows_[r * action_dim_ + k] * gsde_weight(phi, j, k, g);
  }
}

void ActorCritic::backward(ThreadPool& pool) {
  if (!log_std_grad_.empty()) log_std_gradient(log_std_grad_.data());
  const bool trunk = trunk_ != nullptr;
  actor_->begin_backward(d_policy_.data(), trunk);
  critic_->begin_backward(d_value_.data(), trunk);
  if (trunk) trunk_->begin_backward(d_trunk_.data(), false);
  pool.for_each_shard(batch_, shard_size_, [&](size_t shard, size_t begin, size_t end) {
    actor_->backward_rows(shard, begin, end);
    critic_->backward_rows(shard, begin, end);
    if (!trunk) return;
    // The trunk's output feeds both heads: its gradient is the sum of theirs.
    const size_t width = actor_->input_size();
    const float* a = actor_->input_grad().data();
    const float* v = critic_->input_grad().data();
    for (size_t i = begin * width; i < end * width; ++i) d_trunk_[i] = a[i] + v[i];
    trunk_->backward_rows(shard, begin, end);
  });
  // Every network's partial gradients summed in shard order.
  kernels::Network* nets[3] = {trunk_.get(), actor_.get(), critic_.get()};
  kernels::reduce_grads_together(pool, nets);
}

void ActorCritic::value_backward(ThreadPool& pool) {
  if (trunk_) throw std::logic_error("ActorCritic::value_backward: the critic shares a trunk");
  critic_->backward(pool, d_value_.data());
}

void ActorCritic::actor_backward(ThreadPool& pool) {
  if (trunk_) throw std::logic_error("ActorCritic: the policy shares a trunk with the critic");
  actor_->backward(pool, d_policy_.data());
}

void ActorCritic::get_policy_params(std::span<float> out) const {
  const auto actor = actor_->params();
  std::copy(actor.begin(), actor.end(), out.begin());
  std::copy(log_std_.begin(), log_std_.end(),
            out.begin() + static_cast<std::ptrdiff_t>(actor.size()));
}

void ActorCritic::set_policy_params(std::span<const float> in) {
  const auto actor = actor_->params();
  std::copy_n(in.begin(), actor.size(), actor.begin());
  std::copy_n(in.begin() + static_cast<std::ptrdiff_t>(actor.size()), log_std_.size(),
              log_std_.begin());
}

void ActorCritic::policy_backward(ThreadPool& pool, std::span<float> grad) {
  actor_backward(pool);
  get_flat(actor_->grads(), grad, 0);
  if (!log_std_.empty()) log_std_gradient(&grad[actor_->num_params()]);
}

void ActorCritic::distribution(size_t row, float* out) const {
  if (discrete()) {
    std::copy_n(actor_out(row), out_width_, out);
    return;
  }
  GaussianRow g;
  gaussian_row(row, g);
  std::copy_n(g.mean, action_dim_, out);
  std::copy_n(g.log_std, action_dim_, out + action_dim_);
}

float ActorCritic::kl_from(size_t row, const float* old) const {
  if (discrete()) {
    float old_lp[kMaxActions], lp[kMaxActions];
    kernels::log_softmax(old, out_width_, old_lp);
    kernels::log_softmax(actor_out(row), out_width_, lp);
    return kernels::categorical_kl(old_lp, lp, out_width_);
  }
  GaussianRow g;
  gaussian_row(row, g);
  return kernels::gaussian_kl(old, old + action_dim_, g.mean, g.log_std, action_dim_);
}

// The KL's Hessian in output space, per row (p: the row's probabilities; mu,
// sigma: its Gaussian):
//   categorical logits z:  H = diag(p) - p p^T;
//   Gaussian mean:         1 / sigma^2; the log-std parameter: 2 (every row);
//   the book's head:       mu = tanh(m), sigma = softplus(s) + offset, with
//                          H_mu = 1 / sigma^2, H_sigma = 2 / sigma^2 chained
//                          through the elementwise dmu/dm = 1 - tanh^2 (0 where
//                          the mean is clipped) and dsigma/ds = sigmoid(s).
// Every row weighs 1 / batch: F is the Hessian of the batch's mean KL.
void ActorCritic::fisher_vector_product(ThreadPool& pool, std::span<const float> v,
                                        std::span<float> out) {
  if (trunk_) throw std::logic_error("ActorCritic: the policy shares a trunk with the critic");
  const size_t actor_params = actor_->num_params();
  actor_->jvp(pool, v.first(actor_params), std::span<float>(tangent_).first(batch_ * out_width_));
  const float inv_batch = 1.0f / static_cast<float>(batch_);
  pool.for_each_shard(batch_, shard_size_, [&](size_t, size_t begin, size_t end) {
    for (size_t row = begin; row < end; ++row) {
      const float* t = &tangent_[row * out_width_];
      const float* z = actor_out(row);
      float* d = &d_policy_[row * out_width_];
      if (discrete()) {
        float lp[kMaxActions];
        kernels::log_softmax(z, out_width_, lp);
        float p_dot_t = 0.0f;
        for (size_t j = 0; j < out_width_; ++j) p_dot_t += std::exp(lp[j]) * t[j];
        for (size_t j = 0; j < out_width_; ++j)
          d[j] = std::exp(lp[j]) * (t[j] - p_dot_t) * inv_batch;
        continue;
      }
      GaussianRow g;
      gaussian_row(row, g);
      for (size_t k = 0; k < action_dim_; ++k) {
        const float inv_var = 1.0f / (g.std[k] * g.std[k]);
        if (head_ == PolicyHead::Gaussian || head_ == PolicyHead::Gsde) {
          d[k] = t[k] * inv_var * inv_batch;
          continue;
        }
        const float th = std::tanh(z[k]);
        const float dmu = std::fabs(th) < kMuLimit ? 1.0f - th * th : 0.0f;
        const float dsigma = 1.0f / (1.0f + std::exp(-z[action_dim_ + k]));
        d[k] = dmu * dmu * inv_var * t[k] * inv_batch;
        d[action_dim_ + k] = dsigma * dsigma * 2.0f * inv_var * t[action_dim_ + k] * inv_batch;
      }
    }
  });
  actor_backward(pool);
  get_flat(actor_->grads(), out, 0);
  const float* v_log_std = &v[actor_params];
  float* out_log_std = &out[actor_params];
  if (head_ == PolicyHead::Gaussian) {
    for (size_t k = 0; k < log_std_.size(); ++k) out_log_std[k] = 2.0f * v_log_std[k];
    return;
  }
  if (head_ != PolicyHead::Gsde) return;
  // gsde: log sigma_rk's tangent is sum_j w_rjk v_jk (w = d log sigma / d
  // log_std), its Hessian 2; back through w, summed in row order.
  std::fill_n(out_log_std, log_std_.size(), 0.0f);
  GaussianRow g;
  for (size_t r = 0; r < batch_; ++r) {
    gaussian_row(r, g);
    const float* phi = features(r);
    for (size_t k = 0; k < action_dim_; ++k) {
      float tangent = 0.0f;
      for (size_t j = 0; j < latent_; ++j)
        tangent += gsde_weight(phi, j, k, g) * v_log_std[j * action_dim_ + k];
      for (size_t j = 0; j < latent_; ++j)
        out_log_std[j * action_dim_ + k] += gsde_weight(phi, j, k, g) * 2.0f * tangent * inv_batch;
    }
  }
}

double ActorCritic::flops_per_sample(bool policy, bool value, bool with_backward) const {
  const bool trunk = trunk_ != nullptr;
  double flops = trunk ? trunk_->flops_per_sample(with_backward) : 0.0;
  if (policy) flops += actor_->flops_per_sample(with_backward, trunk);
  if (value) flops += critic_->flops_per_sample(with_backward, trunk);
  return flops;
}

double ActorCritic::flops_done() const {
  return (trunk_ ? trunk_->flops_done() : 0.0) + actor_->flops_done() + critic_->flops_done();
}

std::vector<std::span<float>> ActorCritic::param_blocks() {
  std::vector<std::span<float>> blocks;
  if (trunk_) blocks.push_back(trunk_->params());
  blocks.push_back(actor_->params());
  blocks.push_back(critic_->params());
  if (!log_std_.empty()) blocks.push_back(log_std_);
  return blocks;
}

std::vector<std::span<float>> ActorCritic::grad_blocks() {
  std::vector<std::span<float>> blocks;
  if (trunk_) blocks.push_back(trunk_->grads());
  blocks.push_back(actor_->grads());
  blocks.push_back(critic_->grads());
  if (!log_std_grad_.empty()) blocks.push_back(log_std_grad_);
  return blocks;
}

std::vector<BufferView> ActorCritic::state_buffers() {
  std::vector<BufferView> views;
  auto add = [&](const char* name, std::span<float> values) {
    views.push_back({name, Dtype::Float32, values.data(), values.size(), StatePart::Parameters});
  };
  if (trunk_) add("trunk_params", trunk_->params());
  add("actor_params", actor_->params());
  add("critic_params", critic_->params());
  if (!log_std_.empty()) add("log_std", log_std_);
  return views;
}

Digest128 ActorCritic::param_digest() const {
  Hasher h;
  auto add = [&](std::span<const float> values) { h.update(values); };
  if (trunk_) add(trunk_->params());
  add(actor_->params());
  add(critic_->params());
  add(log_std_);
  return h.finish();
}

}  // namespace lockstep::algos
