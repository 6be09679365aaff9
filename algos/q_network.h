#pragma once
// The Q network of value-based learners: an MLP from the observation to one
// value per action, or a dueling one (Wang et al.): a trunk of hidden layers,
// then a value stream V and an advantage stream A, each with hidden layers of
// its own, combined as Q = V + A - mean_a A. A distributional net (C51) has
// `atoms` outputs per action, the logits of its return distribution; the
// dueling combination is then made atom by atom (as Rainbow's).
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "engine/digest.h"
#include "engine/rng.h"
#include "engine/state.h"
#include "engine/thread_pool.h"
#include "kernels/network.h"

namespace lockstep::algos {

struct QNetSpec {
  size_t inputs = 0, actions = 0;
  std::vector<size_t> input_shape;      // the observation's; an image for convolutions
  kernels::ConvStack conv;              // convolutions first (MinAtar: 16 filters 3x3 stride 1)
  std::vector<size_t> hidden{120, 84};  // the trunk (all of the net without dueling)
  std::string activation = "relu";
  // torch: PyTorch's nn.Linear default, weights and biases U(-1/sqrt(fan_in),
  // 1/sqrt(fan_in)) (CleanRL's DQN); he: N(0, 2/fan_in) weights, zero biases
  // (the book's variance scaling 2); orthogonal: gain sqrt 2, zero biases.
  std::string init = "torch";
  bool dueling = false;
  std::vector<size_t> stream_hidden;  // dueling: each stream's hidden layers (the book: [512])
  size_t atoms = 1;                   // outputs per action (C51: 51)
  // Noisy nets (Fortunato et al.): every linear layer's weights and biases are
  // mu + sigma * noise, factorised Gaussian noise f(e_in) f(e_out) with
  // f(x) = sign(x) sqrt|x|; mu and sigma are trained, sigma starts at
  // sigma0 / sqrt(fan_in).
  bool noisy = false;
  double noisy_sigma0 = 0.5;
};

// One network's noisy (linear) layers, by reparametrisation: the network's own
// parameters hold mu + sigma * noise for the current draw, so its forward and
// backward run unchanged; d/dmu is the network's gradient and d/dsigma that
// gradient times the noise.
class NoisyLayers {
 public:
  NoisyLayers(kernels::Network& net, double sigma0);
  size_t noise_count() const { return eps_.size(); }
  void draw(RngStream& rng);  // fresh noise, then the network's weights
  void mean();                // the network's weights = mu (no noise)
  void map_grads();           // d(loss)/d(sigma) from the network's gradient
  std::span<float> mu() { return mu_; }
  std::span<float> sigma() { return sigma_; }
  std::span<const float> mu() const { return mu_; }
  std::span<const float> sigma() const { return sigma_; }
  std::span<float> sigma_grad() { return sigma_grad_; }

 private:
  void apply();
  struct Layer {
    size_t fan_in, fan_out, w_offset, b_offset, eps_in, eps_out;  // eps_*: offsets in eps_
  };
  kernels::Network& net_;
  std::vector<Layer> layers_;
  std::vector<float> mu_, sigma_, sigma_grad_, eps_;  // eps_: f(noise), per layer in then out
};

class QNetwork {
 public:
  // `name` keys the initialiser streams: a target net built with the online
  // net's name starts with the same weights.
  QNetwork(const QNetSpec& spec, size_t max_batch, size_t shard_size, uint64_t seed,
           const std::string& name);
  size_t actions() const { return spec_.actions; }
  size_t max_batch() const { return max_batch_; }

  // Q of a batch of observations (batch x inputs): q() is batch x actions
  // (x atoms: logits, for a distributional net).
  void forward(ThreadPool& pool, const float* obs, size_t batch);
  // first.forward(first_obs) and second.forward(second_obs) of one spec, each
  // stage of both in one parallel region (a DQN target net on s' beside the
  // online net on s): a second thread has work even for a one-shard batch,
  // and the bits are each net's own.
  static void forward_pair(ThreadPool& pool, QNetwork& first, const float* first_obs,
                           QNetwork& second, const float* second_obs, size_t batch);
  std::span<const float> q() const { return {q_.data(), batch_ * outputs()}; }
  size_t outputs() const { return spec_.actions * spec_.atoms; }  // per sample
  // The parameters' gradient for d(loss)/dQ of the last forward (like q()).
  void backward(ThreadPool& pool, const float* d_q);

  std::vector<std::span<float>> params();
  std::vector<std::span<float>> grads();
  // Polyak averaging toward `online` (tau = 1: a copy).
  void track(const QNetwork& online, float tau);
  // Noisy nets: a fresh draw of every layer's noise (RngStream words:
  // noise_words()), or the noise-free weights (deterministic evaluation).
  void draw_noise(RngStream& rng);
  void mean_weights();
  uint64_t noise_words() const;
  std::vector<BufferView> state_buffers(const std::string& prefix);
  Digest128 param_digest() const;
  // Its networks' count of every pass run so far (Network::flops_done).
  double flops_done() const {
    return trunk_->flops_done() + (value_ ? value_->flops_done() : 0.0) +
           (advantage_ ? advantage_->flops_done() : 0.0);
  }

 private:
  void combine(size_t batch);  // q() from the trunk's output, or V + A - mean A

  QNetSpec spec_;
  size_t max_batch_, batch_ = 0;
  std::unique_ptr<kernels::Network> trunk_;              // all of it without dueling
  std::unique_ptr<kernels::Network> value_, advantage_;  // dueling streams
  std::vector<float> q_;                                 // max_batch x actions
  std::vector<float> d_value_, d_advantage_, d_features_;
  std::vector<NoisyLayers> noisy_;  // per network (trunk, value, advantage) with noisy layers
};

}  // namespace lockstep::algos
