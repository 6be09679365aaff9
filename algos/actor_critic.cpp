#include "algos/actor_critic.h"

#include "engine/memory.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "engine/error.h"
#include "engine/memory.h"
#include "envs/registry.h"
#include "envs/shaping.h"
#include "kernels/distributions.h"
#include "kernels/params.h"

namespace lockstep::algos {
namespace {

float softplus(float x) {
  return x > 20.0f ? x : std::log1p(std::exp(x));
}

}  // namespace

// --- Configs -------------------------------------------------------------------------------

void validate(const EnvConfig& c) {
  const envs::EnvInfo& info = envs::find_env(c.env_id);
  if (c.physics == "fast" && !info.has_fast_physics)
    throw InputError("key 'env.physics': " + c.env_id + " has no fast physics");
  if (c.action_noise > 0 && info.spec.action_space.is_discrete())
    throw InputError("key 'wrappers.action_noise' needs continuous actions; " + c.env_id +
                     " is discrete");
  if (c.clip_actions && info.spec.action_space.is_discrete())
    throw InputError("key 'wrappers.clip_actions' needs continuous actions; " + c.env_id +
                     " is discrete");
  if (!std::isfinite(c.reward_scale) || c.reward_scale == 0)
    throw InputError("key 'wrappers.reward_scale' must be a finite non-zero number");
  envs::find_reward_shaping(c.reward_shaping, c.env_id);
}

WrapperOptions wrapper_options(const EnvConfig& c, uint64_t seed, bool training) {
  WrapperOptions w;
  w.action_every = c.action_every;
  w.action_noise = training ? c.action_noise : 0.0;
  w.clip_actions = c.clip_actions;
  w.reward_scale = training ? c.reward_scale : 1.0;
  w.shaping = training ? envs::find_reward_shaping(c.reward_shaping, c.env_id) : nullptr;
  w.noise_seed = seed;
  return w;
}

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
  if (c.actor_hidden.empty() && c.trunk.empty())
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
  if (!c.trunk.empty()) {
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
  // Every network's partial gradients summed in shard order, over one index
  // space of all their parameters cut into fixed chunks.
  kernels::Network* nets[3] = {trunk_.get(), actor_.get(), critic_.get()};
  size_t total = 0;
  for (auto* net : nets) total += net ? net->num_params() : 0;
  pool.for_each_shard(total, 4096, [&](size_t, size_t begin, size_t end) {
    size_t offset = 0;
    for (auto* net : nets) {
      if (!net) continue;
      const size_t n = net->num_params();
      const size_t lo = std::max(begin, offset), hi = std::min(end, offset + n);
      if (lo < hi) net->reduce_grads(lo - offset, hi - offset);
      offset += n;
    }
  });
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

// --- BlockOptimizer ------------------------------------------------------------------------

BlockOptimizer::BlockOptimizer(const OptimizerConfig& c,
                               const std::vector<std::span<float>>& blocks, uint64_t total_updates)
    : config_(c) {
  schedule_.kind =
      c.anneal_lr ? kernels::LrSchedule::Kind::Linear : kernels::LrSchedule::Kind::Constant;
  schedule_.initial = c.lr;
  schedule_.final = c.final_lr;
  schedule_.steps = std::max<uint64_t>(total_updates, 1);
  for (const auto& block : blocks) {
    if (c.kind == "adam")
      adam_.emplace_back(block.size(),
                         kernels::AdamConfig{c.beta1, c.beta2, c.adam_eps, c.weight_decay, false});
    else
      rmsprop_.emplace_back(block.size(),
                            kernels::RmsPropConfig{kernels::RmsPropConfig::Style::Torch,
                                                   c.rmsprop_alpha, 0.0, c.rmsprop_eps});
  }
}

double BlockOptimizer::step(const std::vector<std::span<float>>& params,
                            const std::vector<std::span<float>>& grads, uint64_t update) {
  const double norm = config_.max_grad_norm > 0
                          ? kernels::clip_global_norm(grads, config_.max_grad_norm)
                          : kernels::global_norm(grads);
  const double lr = schedule_.at(update);
  for (size_t b = 0; b < params.size(); ++b) {
    if (!adam_.empty()) {
      adam_[b].step(params[b], grads[b], lr);
    } else {
      if (config_.weight_decay > 0)
        for (size_t i = 0; i < params[b].size(); ++i)
          grads[b][i] += static_cast<float>(config_.weight_decay) * params[b][i];
      rmsprop_[b].step(params[b], grads[b], lr);
    }
  }
  return norm;
}

std::vector<BufferView> BlockOptimizer::state_buffers() {
  std::vector<BufferView> views;
  auto add = [&](std::vector<BufferView> block_views, size_t block) {
    const std::string suffix = "_block" + std::to_string(block);
    for (BufferView& v : block_views) {
      v.name.append(suffix);
      views.push_back(std::move(v));
    }
  };
  for (size_t b = 0; b < adam_.size(); ++b) add(adam_[b].state_buffers(), b);
  for (size_t b = 0; b < rmsprop_.size(); ++b) add(rmsprop_[b].state_buffers(), b);
  return views;
}

// --- The shared half of an on-policy update ------------------------------------------------

namespace {

// Sizes beyond these are typos, not experiments; within them the memory
// budget below decides.
constexpr uint64_t kMaxWidth = uint64_t{1} << 16;  // units in one hidden layer

void check_layers(const std::string& key, const std::vector<size_t>& widths) {
  if (widths.size() > 64) throw InputError("key '" + key + "' has more than 64 layers");
  for (size_t w : widths) {
    if (w < 1) throw InputError("key '" + key + "': every layer needs at least one unit");
    if (w > kMaxWidth)
      throw InputError("key '" + key + "' must be at most " + std::to_string(kMaxWidth) +
                       " units a layer, got " + std::to_string(w));
  }
}

// Parameters of a stack of dense layers from `in` inputs to `out` outputs.
long double dense_params(long double in, const std::vector<size_t>& hidden, long double out,
                         long double& widths) {
  long double params = 0;
  for (size_t h : hidden) {
    params += (in + 1) * static_cast<long double>(h);
    widths += static_cast<long double>(h);
    in = static_cast<long double>(h);
  }
  widths += out;
  return params + (in + 1) * out;
}

}  // namespace

void validate(const OnPolicyConfig& c, const std::string& t, uint64_t max_batch) {
  check_layers("net.trunk", c.net.trunk);
  check_layers("net.actor_hidden", c.net.actor_hidden);
  check_layers("net.critic_hidden", c.net.critic_hidden);
  validate(c.env);
  // What the run allocates, before it does: rollout, networks with their
  // gradients, Adam moments and per-shard partials, activations, the
  // environments and the update log.
  const EnvSpec& spec = envs::find_env(c.env.env_id).spec;
  const long double obs = static_cast<long double>(spec.observation_space.flat_size());
  const long double actions = spec.action_space.is_discrete()
                                  ? static_cast<long double>(spec.action_space.n)
                                  : 2.0L * static_cast<long double>(spec.action_space.flat_size());
  long double widths = 0, params = 0;
  long double in = obs;
  if (!c.net.trunk.empty()) {
    params += dense_params(obs, {c.net.trunk.begin(), c.net.trunk.end() - 1},
                           static_cast<long double>(c.net.trunk.back()), widths);
    in = static_cast<long double>(c.net.trunk.back());
  }
  params += dense_params(in, c.net.actor_hidden, actions, widths) +
            dense_params(in, c.net.critic_hidden, 1, widths);
  const long double batch = static_cast<long double>(max_batch ? max_batch : c.steps_per_update());
  const long double shards =
      std::ceil(batch / static_cast<long double>(std::max<size_t>(c.env.shard_size, 1)));
  const long double envs = static_cast<long double>(c.env.num_envs);
  MemoryBudget()
      .add("the rollout", {static_cast<long double>(c.rollout_steps), envs, obs + actions + 8, 4})
      .add("the networks", {params, 4, 5 + shards})
      .add("their activations", {batch, widths + obs, 4, 3})
      .add("the environments", {envs, obs * 16 + 256})
      .add("the update log",
           {static_cast<long double>(c.total_steps) /
                static_cast<long double>(std::max<uint64_t>(c.steps_per_update(), 1)),
            200, 3})
      .check("this config");
  if (c.total_steps < c.steps_per_update())
    throw InputError("key 'total_steps' (" + std::to_string(c.total_steps) +
                     ") must be at least one rollout, '" + t +
                     ".rollout_steps' x 'num_envs' = " + std::to_string(c.steps_per_update()));
}

void normalize_advantages(float* values, size_t n) {
  double mean = 0, var = 0;
  for (size_t k = 0; k < n; ++k) mean += values[k];
  mean /= static_cast<double>(n);
  for (size_t k = 0; k < n; ++k) var += (values[k] - mean) * (values[k] - mean);
  const double std = std::sqrt(var / static_cast<double>(n > 1 ? n - 1 : 1));
  for (size_t k = 0; k < n; ++k) values[k] = static_cast<float>((values[k] - mean) / (std + 1e-8));
}

OnPolicyRun::OnPolicyRun(const OnPolicyConfig& c, ThreadPool& pool_, size_t max_batch)
    : config(c),
      pool(pool_),
      total_updates(c.total_steps / c.steps_per_update()),
      env(c.env, pool_, c.seed, true),
      agent(c.net, env.spec(), max_batch, c.env.shard_size, c.seed),
      optimizer(c.optim, agent.param_blocks(), total_updates),
      rollout(c.rollout_steps, c.env.num_envs, env.spec().observation_space.flat_size(),
              agent.action_dim(), agent.discrete()),
      params(agent.param_blocks()),
      grads(agent.grad_blocks()) {
  episodes.reserve(c.steps_per_update());  // at most one episode per step: never reallocates
  env.reset();
}

bool OnPolicyRun::more(uint64_t until_steps) const {
  return update() < total_updates && (until_steps == 0 || steps() < until_steps) &&
         (config.total_episodes == 0 || episodes_done() < config.total_episodes);
}

void OnPolicyRun::collect() {
  episodes.clear();
  env.collect(pool, agent, rollout, steps() / config.env.num_envs, config.gamma, episodes, times);
  counters[1] += config.steps_per_update();
  counters[2] += episodes.size();
  PhaseTimer timer(times.advantages);
  compute_gae(rollout, config.gamma, config.gae_lambda, pool, config.env.shard_size);
}

UpdateStats OnPolicyRun::count(UpdateStats stats) {
  stats.update = ++counters[0];
  stats.steps = steps();
  stats.digest = state_digest();
  return stats;
}

std::vector<BufferView> OnPolicyRun::state_buffers() {
  std::vector<BufferView> views = agent.state_buffers();
  for (const BufferView& v : optimizer.state_buffers()) views.push_back(v);
  for (const BufferView& v : env.state_buffers()) views.push_back(v);
  views.push_back(view_of("counters", counters, StatePart::Rng));
  return views;
}

StateDigest OnPolicyRun::state_digest() {
  if (digest_views_.empty()) {  // once: the buffers never move after construction
    digest_views_ = state_buffers();
  }
  return digest_of(digest_views_);
}

StateDigest digest_of(const std::vector<BufferView>& state) {
  Hasher total, parts[4];  // parameters, optimiser, environment, rng
  for (const BufferView& b : state) {
    const size_t bytes = b.count * dtype_size(b.dtype);
    total.update(b.data, bytes);
    if (b.part != StatePart::Replay) parts[static_cast<int>(b.part) - 1].update(b.data, bytes);
  }
  return {total.finish(), parts[0].finish(), parts[1].finish(), parts[2].finish(),
          parts[3].finish()};
}

// --- Rollout and GAE -----------------------------------------------------------------------

Rollout::Rollout(size_t steps_, size_t envs_, size_t obs_dim_, size_t action_dim_, bool discrete)
    : steps(steps_),
      envs(envs_),
      obs_dim(obs_dim_),
      action_dim(action_dim_),
      obs(steps_ * envs_ * obs_dim_),
      log_probs(steps_ * envs_),
      values(steps_ * envs_),
      rewards(steps_ * envs_),
      dones(steps_ * envs_),
      last_values(envs_),
      advantages(steps_ * envs_),
      returns(steps_ * envs_) {
  if (discrete)
    int_actions.resize(steps_ * envs_);
  else
    float_actions.resize(steps_ * envs_ * action_dim_);
}

void compute_gae(Rollout& r, double gamma, double lambda, ThreadPool& pool, size_t shard_size) {
  const auto g = static_cast<float>(gamma), gl = static_cast<float>(gamma * lambda);
  const size_t n = r.envs;
  pool.for_each_shard(n, shard_size, [&](size_t, size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      float advantage = 0.0f;
      for (size_t t = r.steps; t-- > 0;) {
        const size_t k = t * n + i;
        const float next_value = t + 1 == r.steps ? r.last_values[i] : r.values[k + n];
        const float nonterminal = r.dones[k] ? 0.0f : 1.0f;
        const float delta = r.rewards[k] + g * next_value * nonterminal - r.values[k];
        advantage = delta + gl * nonterminal * advantage;
        r.advantages[k] = advantage;
        r.returns[k] = advantage + r.values[k];
      }
    }
  });
}

// --- OnPolicyEnv ---------------------------------------------------------------------------

OnPolicyEnv::OnPolicyEnv(const EnvConfig& c, ThreadPool& pool, uint64_t seed, bool training)
    : config_(c), seed_(seed), training_(training) {
  validate(c);
  VectorEnvOptions options;
  options.num_envs = c.num_envs;
  options.shard_size = c.shard_size;
  options.physics = c.physics == "fast" ? Physics::Fast : Physics::Exact;
  options.max_episode_steps = c.max_episode_steps;
  env_ = std::make_unique<WrappedVectorEnv>(envs::make_vector_env(c.env_id, options, pool),
                                            wrapper_options(c, seed, training));
  const size_t n = env_->num_envs(), d = env_->obs_dim();
  if (c.normalize_obs) obs_stats_ = RunningMeanStd(d);
  if (c.normalize_reward) return_stats_ = RunningMeanStd(1);
  discounted_return_.assign(n, 0.0);
  obs_.resize(n * d);
  final_obs_.resize(n * d);
  final_rows_.reserve(n);
  if (env_->spec().action_space.is_discrete())
    int_actions_.resize(n);
  else
    float_actions_.resize(n * env_->action_dim());
}

void OnPolicyEnv::observe(std::span<const float> raw, bool update_stats) {
  std::copy(raw.begin(), raw.end(), obs_.begin());
  if (!config_.normalize_obs) return;
  if (update_stats) obs_stats_.update(raw.data(), num_envs());
  obs_stats_.normalize(obs_.data(), num_envs(), config_.obs_clip);
}

void OnPolicyEnv::reset() {
  env_->reset(seed_);
  std::fill(discounted_return_.begin(), discounted_return_.end(), 0.0);
  observe(env_->observations(), training_);
}

void OnPolicyEnv::collect(ThreadPool& pool, ActorCritic& agent, Rollout& r,
                          uint64_t first_vector_step, double gamma,
                          std::vector<EpisodeRecord>& episodes, PhaseTimes& times) {
  const size_t n = num_envs(), d = env_->obs_dim(), ad = env_->action_dim();
  const bool discrete = agent.discrete();
  const uint64_t words = agent.words_per_sample();
  const bool wrapped = env_->changes_actions();
  for (size_t t = 0; t < r.steps; ++t) {
    const uint64_t vector_step = first_vector_step + t;
    float* obs_t = &r.obs[t * n * d];
    std::copy(obs_.begin(), obs_.end(), obs_t);
    {
      PhaseTimer timer(times.forward);
      agent.forward_policy(pool, obs_t, n);
    }
    {
      PhaseTimer timer(times.sampling);
      // Each instance draws from its own stream into its own slots: shards in any order.
      pool.for_each_shard(n, config_.shard_size, [&](size_t, size_t begin, size_t end) {
        for (size_t i = begin; i < end; ++i) {
          RngStream rng(seed_, StreamPurpose::Sample, static_cast<uint32_t>(i),
                        vector_step * words);
          r.log_probs[t * n + i] = discrete ? agent.sample(i, rng, false, &int_actions_[i])
                                            : agent.sample(i, rng, false, &float_actions_[i * ad]);
        }
      });
    }
    {
      PhaseTimer timer(times.env);
      if (discrete)
        env_->step(std::span<const int32_t>(int_actions_));
      else
        env_->step(std::span<const float>(float_actions_));
    }
    PhaseTimer timer(times.sampling);
    // The executed actions go into the rollout, with their log-probabilities
    // when a wrapper changed them.
    if (discrete) {
      std::copy_n(env_->executed_int_actions().begin(), n, &r.int_actions[t * n]);
      if (wrapped)
        for (size_t i = 0; i < n; ++i)
          r.log_probs[t * n + i] = agent.log_prob(i, &r.int_actions[t * n + i]);
    } else {
      std::copy_n(env_->executed_float_actions().begin(), n * ad, &r.float_actions[t * n * ad]);
      if (wrapped)
        for (size_t i = 0; i < n; ++i)
          r.log_probs[t * n + i] = agent.log_prob(i, &r.float_actions[(t * n + i) * ad]);
    }
    const auto rewards = env_->rewards();
    const auto terminated = env_->terminated(), truncated = env_->truncated();
    if (config_.normalize_reward) {
      for (size_t i = 0; i < n; ++i)
        discounted_return_[i] =
            discounted_return_[i] * gamma * (terminated[i] ? 0.0 : 1.0) + rewards[i];
      return_stats_.update(discounted_return_.data(), n);
    }
    const double reward_scale =
        config_.normalize_reward ? 1.0 / std::sqrt(return_stats_.var()[0] + 1e-8) : 1.0;
    for (size_t i = 0; i < n; ++i) {
      double reward = rewards[i] * reward_scale;
      if (config_.normalize_reward)
        reward = std::clamp(reward, -config_.reward_clip, config_.reward_clip);
      r.rewards[t * n + i] = static_cast<float>(reward);
      r.dones[t * n + i] = terminated[i] || truncated[i];
    }
    // Time-limit truncation: bootstrap from the final observation.
    final_rows_.clear();
    if (config_.bootstrap_truncated)
      for (size_t i = 0; i < n; ++i)
        if (truncated[i] && !terminated[i]) final_rows_.push_back(static_cast<uint32_t>(i));
    if (!final_rows_.empty()) {
      const auto final_obs = env_->final_observations();
      for (size_t k = 0; k < final_rows_.size(); ++k)
        std::memcpy(&final_obs_[k * d], &final_obs[final_rows_[k] * d], d * sizeof(float));
      if (config_.normalize_obs)
        obs_stats_.normalize(final_obs_.data(), final_rows_.size(), config_.obs_clip);
      agent.forward_value(pool, final_obs_.data(), final_rows_.size());
      const auto v = agent.values();
      for (size_t k = 0; k < final_rows_.size(); ++k)
        r.rewards[t * n + final_rows_[k]] += static_cast<float>(gamma) * v[k];
    }
    for (const EpisodeEnd& e : env_->finished_episodes())
      episodes.push_back(
          {(vector_step + 1) * n, e.instance, e.length, e.episode_return, e.terminated});
    observe(env_->observations(), training_);
  }
  // V of every rollout observation, in batches as large as the agent takes
  // (the critic is unchanged during collection), then of the next observation.
  PhaseTimer timer(times.forward);
  const size_t rows = r.steps * n, chunk = agent.max_batch();
  for (size_t begin = 0; begin < rows; begin += chunk) {
    const size_t count = std::min(chunk, rows - begin);
    agent.forward_value(pool, &r.obs[begin * d], count);
    std::copy_n(agent.values().begin(), count, &r.values[begin]);
  }
  agent.forward_value(pool, obs_.data(), n);
  std::copy_n(agent.values().begin(), n, r.last_values.begin());
}

void OnPolicyEnv::draw_actions(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step,
                               bool deterministic, std::span<int32_t> int_actions,
                               std::span<float> float_actions) {
  const size_t n = num_envs(), ad = env_->action_dim();
  const uint64_t words = agent.words_per_sample();
  // One parallel region: each shard's rows go through the actor, then draw
  // their actions while the outputs are in cache (the agent's shards must be
  // the env's, as forward_policy would cut them).
  if (agent.shard_size() != config_.shard_size)
    throw std::logic_error("draw_actions: the agent's shard size is not the env's");
  agent.begin_policy(obs_.data(), n);
  pool.for_each_shard(n, config_.shard_size, [&](size_t, size_t begin, size_t end) {
    agent.policy_rows(begin, end);
    for (size_t i = begin; i < end; ++i) {
      RngStream rng(seed_, StreamPurpose::Evaluation, static_cast<uint32_t>(i),
                    vector_step * words);
      if (agent.discrete())
        agent.sample(i, rng, deterministic, &int_actions[i]);
      else
        agent.sample(i, rng, deterministic, &float_actions[i * ad]);
    }
  });
}

void OnPolicyEnv::step(std::span<const int32_t> actions) {
  env_->step(actions);
  observe(env_->observations(), training_);
}
void OnPolicyEnv::step(std::span<const float> actions) {
  env_->step(actions);
  observe(env_->observations(), training_);
}

void OnPolicyEnv::act(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step,
                      bool deterministic, std::vector<EpisodeRecord>& episodes) {
  draw_actions(pool, agent, vector_step, deterministic, int_actions_, float_actions_);
  if (agent.discrete())
    step(std::span<const int32_t>(int_actions_));
  else
    step(std::span<const float>(float_actions_));
  const size_t n = num_envs();
  for (const EpisodeEnd& e : env_->finished_episodes())
    episodes.push_back(
        {(vector_step + 1) * n, e.instance, e.length, e.episode_return, e.terminated});
}

std::vector<BufferView> OnPolicyEnv::state_buffers() {
  std::vector<BufferView> views = env_->state_buffers();
  if (config_.normalize_obs) obs_stats_.append_state("obs_stats", views);
  if (config_.normalize_reward) return_stats_.append_state("return_stats", views);
  views.push_back(view_of("discounted_return", discounted_return_, StatePart::Environment));
  views.push_back(view_of("current_obs", obs_, StatePart::Environment));
  return views;
}

}  // namespace lockstep::algos
