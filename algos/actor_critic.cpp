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
  else
    throw InputError(
        "key 'net.head' must be auto, categorical, gaussian or gaussian_sigma, got \"" + c.head +
        "\"");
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
  if (head_ == PolicyHead::Gaussian) {
    log_std_.assign(action_dim_, static_cast<float>(c.init_log_std));
    log_std_grad_.assign(action_dim_, 0.0f);
    d_log_std_rows_.assign(max_batch * action_dim_, 0.0f);
  }
  d_policy_.resize(max_batch * out_width_);
  d_value_.resize(max_batch);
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
  for (size_t k = 0; k < action_dim_; ++k) {
    const float noise = rng.normal_float();
    action[k] = deterministic ? g.mean[k] : g.mean[k] + g.std[k] * noise;
  }
  return kernels::gaussian_log_prob(g.mean, g.log_std, action, action_dim_);
}

void ActorCritic::zero_policy_grads(size_t batch) {
  batch_ = batch;
  std::fill_n(d_policy_.begin(), batch * out_width_, 0.0f);
  std::fill_n(d_value_.begin(), batch, 0.0f);
  std::fill_n(d_log_std_rows_.begin(), std::min(d_log_std_rows_.size(), batch * action_dim_), 0.0f);
}

void ActorCritic::backward(ThreadPool& pool) {
  if (!log_std_grad_.empty()) {  // row order: the same sum for any thread count
    std::fill(log_std_grad_.begin(), log_std_grad_.end(), 0.0f);
    for (size_t r = 0; r < batch_; ++r)
      for (size_t k = 0; k < action_dim_; ++k)
        log_std_grad_[k] += d_log_std_rows_[r * action_dim_ + k];
  }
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
