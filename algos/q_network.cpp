#include "algos/q_network.h"

#include <cmath>
#include <stdexcept>

#include "engine/digest.h"
#include "kernels/activation.h"
#include "kernels/params.h"

namespace lockstep::algos {
namespace {

// Layers of `units` on `inputs` features: hidden ones with the activation,
// then (outputs > 0) a linear output layer; with `image`, the spec's
// convolutions first, on the observation's image.
kernels::NetSpec layers(const std::string& name, size_t inputs, const std::vector<size_t>& hidden,
                        size_t outputs, const QNetSpec& q, bool image = false) {
  kernels::NetSpec net;
  net.name = name;
  net.input_shape = {inputs};
  const kernels::Activation act = kernels::parse_activation(q.activation);
  size_t fan_in = inputs;
  auto add = [&](kernels::LayerSpec layer, bool output) {
    const auto bound = static_cast<float>(1.0 / std::sqrt(static_cast<double>(fan_in)));
    if (q.init == "torch") {
      layer.weight_init = {kernels::Init::Uniform, 1.0f, -bound, bound};
      layer.bias_init = {kernels::Init::Uniform, 1.0f, -bound, bound};
    } else if (q.init == "he") {
      layer.weight_init = {kernels::Init::He, 1.0f, 0.0f, 0.0f};
      layer.bias_init = {kernels::Init::Constant, 1.0f, 0.0f, 0.0f};
    } else {
      layer.weight_init = {kernels::Init::Orthogonal, output ? 1.0f : std::sqrt(2.0f), 0.0f, 0.0f};
      layer.bias_init = {kernels::Init::Constant, 1.0f, 0.0f, 0.0f};
    }
    net.layers.push_back(layer);
  };
  if (image && !q.conv.empty()) {
    net.input_shape = q.input_shape;
    size_t h = q.input_shape[0], w = q.input_shape[1], c = q.input_shape[2];
    for (size_t l = 0; l < q.conv.filters.size(); ++l) {
      const size_t k = q.conv.kernels[l], stride = q.conv.strides[l];
      fan_in = k * k * c;
      add(kernels::conv2d(q.conv.filters[l], k, stride, act), false);
      h = h >= k ? (h - k) / stride + 1 : 0;  // too small: the Network names the layer
      w = w >= k ? (w - k) / stride + 1 : 0;
      c = q.conv.filters[l];
    }
    fan_in = h * w * c;
  }
  for (size_t units : hidden) {
    add(kernels::dense(units, act), false);
    fan_in = units;
  }
  if (outputs > 0) add(kernels::dense(outputs, kernels::Activation::Identity), true);
  return net;
}

}  // namespace

NoisyLayers::NoisyLayers(kernels::Network& net, double sigma0) : net_(net) {
  const auto params = net.params();
  mu_.assign(params.begin(), params.end());
  sigma_.assign(params.size(), 0.0f);
  sigma_grad_.assign(params.size(), 0.0f);
  size_t eps = 0;
  for (size_t l = 0; l < net.spec().layers.size(); ++l) {
    if (net.spec().layers[l].kind == kernels::LayerSpec::Kind::Conv2d) continue;  // mu only
    const size_t fan_in = net.fan_in(l), fan_out = net.spec().layers[l].units;
    layers_.push_back(
        {fan_in, fan_out, net.weight_offset(l), net.bias_offset(l), eps, eps + fan_in});
    const auto s = static_cast<float>(sigma0 / std::sqrt(static_cast<double>(fan_in)));
    std::fill_n(&sigma_[net.weight_offset(l)], fan_in * fan_out, s);
    std::fill_n(&sigma_[net.bias_offset(l)], fan_out, s);
    eps += fan_in + fan_out;
  }
  eps_.assign(eps, 0.0f);
}

void NoisyLayers::draw(RngStream& rng) {
  for (float& e : eps_) {
    const double x = rng.normal();
    e = static_cast<float>(x < 0 ? -std::sqrt(-x) : std::sqrt(x));
  }
  apply();
}

void NoisyLayers::mean() {
  std::fill(eps_.begin(), eps_.end(), 0.0f);
  apply();
}

// w = mu + sigma f(e_in) f(e_out) (weights fan_in x fan_out, row = input), b = mu + sigma f(e_out).
void NoisyLayers::apply() {
  const auto w = net_.params();
  if (layers_.size() != net_.spec().layers.size())  // convolutions: their weights are mu
    std::copy(mu_.begin(), mu_.end(), w.begin());
  for (const Layer& l : layers_) {
    for (size_t i = 0; i < l.fan_in; ++i)
      for (size_t o = 0; o < l.fan_out; ++o) {
        const size_t k = l.w_offset + i * l.fan_out + o;
        w[k] = mu_[k] + sigma_[k] * (eps_[l.eps_in + i] * eps_[l.eps_out + o]);
      }
    for (size_t o = 0; o < l.fan_out; ++o)
      w[l.b_offset + o] = mu_[l.b_offset + o] + sigma_[l.b_offset + o] * eps_[l.eps_out + o];
  }
}

void NoisyLayers::map_grads() {
  const auto g = net_.grads();
  for (const Layer& l : layers_) {
    for (size_t i = 0; i < l.fan_in; ++i)
      for (size_t o = 0; o < l.fan_out; ++o) {
        const size_t k = l.w_offset + i * l.fan_out + o;
        sigma_grad_[k] = g[k] * (eps_[l.eps_in + i] * eps_[l.eps_out + o]);
      }
    for (size_t o = 0; o < l.fan_out; ++o)
      sigma_grad_[l.b_offset + o] = g[l.b_offset + o] * eps_[l.eps_out + o];
  }
}

QNetwork::QNetwork(const QNetSpec& spec, size_t max_batch, size_t shard_size, uint64_t seed,
                   const std::string& name)
    : spec_(spec), max_batch_(max_batch), q_(max_batch * spec.actions * spec.atoms) {
  const size_t Z = spec_.atoms;
  if (!spec_.dueling) {
    trunk_ = std::make_unique<kernels::Network>(
        layers(name, spec_.inputs, spec_.hidden, spec_.actions * Z, spec_, true), max_batch,
        shard_size, seed);
    if (spec_.noisy) noisy_.emplace_back(*trunk_, spec_.noisy_sigma0);
    return;
  }
  if (spec_.hidden.empty() && spec_.conv.empty())
    throw std::logic_error("a dueling net needs a trunk");
  trunk_ = std::make_unique<kernels::Network>(
      layers(name + "/trunk", spec_.inputs, spec_.hidden, 0, spec_, true), max_batch, shard_size,
      seed);
  const size_t features = trunk_->output_size();
  value_ = std::make_unique<kernels::Network>(
      layers(name + "/value", features, spec_.stream_hidden, Z, spec_), max_batch, shard_size,
      seed);
  advantage_ = std::make_unique<kernels::Network>(
      layers(name + "/advantage", features, spec_.stream_hidden, spec_.actions * Z, spec_),
      max_batch, shard_size, seed);
  if (spec_.noisy)
    for (kernels::Network* net : {trunk_.get(), value_.get(), advantage_.get()})
      noisy_.emplace_back(*net, spec_.noisy_sigma0);
  d_value_.assign(max_batch * Z, 0.0f);
  d_advantage_.assign(max_batch * spec_.actions * Z, 0.0f);
  d_features_.assign(max_batch * features, 0.0f);
}

void QNetwork::forward(ThreadPool& pool, const float* obs, size_t batch) {
  trunk_->forward(pool, obs, batch);
  if (spec_.dueling) {
    const float* features = trunk_->output().data();
    value_->forward(pool, features, batch);
    advantage_->forward(pool, features, batch);
  }
  combine(batch);
}

void QNetwork::forward_pair(ThreadPool& pool, QNetwork& first, const float* first_obs,
                            QNetwork& second, const float* second_obs, size_t batch) {
  if (first.spec_.dueling != second.spec_.dueling)
    throw std::logic_error("forward_pair needs two nets of one spec");
  kernels::Network* trunks[] = {first.trunk_.get(), second.trunk_.get()};
  const float* inputs[] = {first_obs, second_obs};
  kernels::forward_together(pool, trunks, inputs, batch);
  if (first.spec_.dueling) {
    kernels::Network* streams[] = {first.value_.get(), first.advantage_.get(), second.value_.get(),
                                   second.advantage_.get()};
    const float* first_features = first.trunk_->output().data();
    const float* second_features = second.trunk_->output().data();
    const float* features[] = {first_features, first_features, second_features, second_features};
    kernels::forward_together(pool, streams, features, batch);
  }
  first.combine(batch);
  second.combine(batch);
}

void QNetwork::combine(size_t batch) {
  batch_ = batch;
  const size_t A = spec_.actions, Z = spec_.atoms;
  if (!spec_.dueling) {
    std::copy_n(trunk_->output().begin(), batch * A * Z, q_.begin());
    return;
  }
  const auto v = value_->output(), adv = advantage_->output();
  // Output (b, a, z) is at (b A + a) Z + z; V's (b, z) at b Z + z.
  for (size_t b = 0; b < batch; ++b)
    for (size_t z = 0; z < Z; ++z) {
      double mean = 0;
      for (size_t a = 0; a < A; ++a) mean += adv[(b * A + a) * Z + z];
      const auto centre = static_cast<float>(mean / static_cast<double>(A));
      for (size_t a = 0; a < A; ++a)
        q_[(b * A + a) * Z + z] = v[b * Z + z] + adv[(b * A + a) * Z + z] - centre;
    }
}

void QNetwork::backward(ThreadPool& pool, const float* d_q) {
  if (!spec_.dueling) {
    trunk_->backward(pool, d_q);
    for (NoisyLayers& n : noisy_) n.map_grads();
    return;
  }
  // dQ_a/dV = 1, dQ_a/dA_c = [a = c] - 1/|A| (atom by atom).
  const size_t A = spec_.actions, Z = spec_.atoms, batch = batch_;
  for (size_t b = 0; b < batch; ++b)
    for (size_t z = 0; z < Z; ++z) {
      double sum = 0;
      for (size_t a = 0; a < A; ++a) sum += d_q[(b * A + a) * Z + z];
      d_value_[b * Z + z] = static_cast<float>(sum);
      const auto mean = static_cast<float>(sum / static_cast<double>(A));
      for (size_t a = 0; a < A; ++a)
        d_advantage_[(b * A + a) * Z + z] = d_q[(b * A + a) * Z + z] - mean;
    }
  value_->backward(pool, d_value_.data(), true);
  advantage_->backward(pool, d_advantage_.data(), true);
  const auto dv = value_->input_grad(), da = advantage_->input_grad();
  const size_t width = trunk_->output_size();  // hidden may be empty: conv features alone
  for (size_t k = 0; k < batch * width; ++k) d_features_[k] = dv[k] + da[k];
  trunk_->backward(pool, d_features_.data());
  for (NoisyLayers& n : noisy_) n.map_grads();
}

// Noisy: mu and sigma of each network (the networks' own parameters are
// derived from them at every draw).
std::vector<std::span<float>> QNetwork::params() {
  if (!noisy_.empty()) {
    std::vector<std::span<float>> blocks;
    for (NoisyLayers& n : noisy_) blocks.push_back(n.mu());
    for (NoisyLayers& n : noisy_) blocks.push_back(n.sigma());
    return blocks;
  }
  if (!spec_.dueling) return {trunk_->params()};
  return {trunk_->params(), value_->params(), advantage_->params()};
}

std::vector<std::span<float>> QNetwork::grads() {
  std::vector<std::span<float>> blocks = {trunk_->grads()};
  if (spec_.dueling) {
    blocks.push_back(value_->grads());
    blocks.push_back(advantage_->grads());
  }
  for (NoisyLayers& n : noisy_) blocks.push_back(n.sigma_grad());
  return blocks;
}

void QNetwork::draw_noise(RngStream& rng) {
  for (NoisyLayers& n : noisy_) n.draw(rng);
}

void QNetwork::mean_weights() {
  for (NoisyLayers& n : noisy_) n.mean();
}

uint64_t QNetwork::noise_words() const {
  uint64_t count = 0;
  for (const NoisyLayers& n : noisy_) count += n.noise_count();
  return 4 * count;  // a normal draw takes two doubles
}

void QNetwork::track(const QNetwork& online, float tau) {
  auto follow_values = [tau](std::span<const float> from, std::span<float> to) {
    if (tau >= 1.0f)
      std::copy(from.begin(), from.end(), to.begin());
    else
      kernels::polyak_update(from, to, tau);
  };
  if (!noisy_.empty()) {  // mu and sigma (the weights follow at the next draw)
    for (size_t k = 0; k < noisy_.size(); ++k) {
      follow_values(online.noisy_[k].mu(), noisy_[k].mu());
      follow_values(online.noisy_[k].sigma(), noisy_[k].sigma());
    }
    return;
  }
  auto follow = [&](const kernels::Network& from, kernels::Network& to) {
    follow_values(from.params(), to.params());
  };
  follow(*online.trunk_, *trunk_);
  if (spec_.dueling) {
    follow(*online.value_, *value_);
    follow(*online.advantage_, *advantage_);
  }
}

std::vector<BufferView> QNetwork::state_buffers(const std::string& prefix) {
  std::vector<BufferView> views;
  auto add = [&](const std::string& name, std::span<float> values) {
    views.push_back(
        {prefix + name, Dtype::Float32, values.data(), values.size(), StatePart::Parameters});
  };
  if (!noisy_.empty()) {
    const char* names[] = {"_trunk", "_value", "_advantage"};
    for (size_t k = 0; k < noisy_.size(); ++k) {
      const std::string net = spec_.dueling ? names[k] : "";
      add(net + "_mu", noisy_[k].mu());
      add(net + "_sigma", noisy_[k].sigma());
    }
    return views;
  }
  add("_params", trunk_->params());
  if (spec_.dueling) {
    add("_value_params", value_->params());
    add("_advantage_params", advantage_->params());
  }
  return views;
}

Digest128 QNetwork::param_digest() const {
  Hasher h;
  if (!noisy_.empty()) {
    for (const NoisyLayers& n : noisy_) {
      h.update(n.mu());
      h.update(n.sigma());
    }
    return h.finish();
  }
  auto add = [&](const kernels::Network& net) { h.update(net.params()); };
  add(*trunk_);
  if (spec_.dueling) {
    add(*value_);
    add(*advantage_);
  }
  return h.finish();
}

}  // namespace lockstep::algos
