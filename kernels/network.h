#pragma once
// An MLP / ConvNet built from a small description, with fused layers:
//   forward:  bias, GEMM and activation in one pass over the output
//             (kernels/linear.h);
//   backward: the activation derivative (from the stored output) fused into
//             the incoming gradient, then dW = X^T dZ, db = colsum(dZ),
//             dX = dZ W^T.
// Rows are samples (batch-major). Convolutions are NHWC, VALID, via im2col +
// GEMM: NHWC keeps a sample's channels contiguous, so an im2col row is a run of
// contiguous patch pixels and the GEMM output is already the next layer's NHWC
// input (and the flatten before a linear layer is free).
//
// Determinism: the batch is cut into shards of `shard_size` samples (config,
// never the thread count). Each shard computes its rows and its own partial
// gradient; the gradient is the sum of the partials in shard order.
#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "engine/thread_pool.h"
#include "kernels/activation.h"
#include "kernels/init.h"

namespace lockstep::kernels {

struct LayerSpec {
  enum class Kind { Linear, Conv2d };
  Kind kind = Kind::Linear;
  size_t units = 0;   // Linear: outputs; Conv2d: filters
  size_t kernel = 0;  // Conv2d: square kernel size
  size_t stride = 1;  // Conv2d
  Activation activation = Activation::Identity;
  float offset = 0.0f;  // added after the activation (softplus + 0.1)
  InitSpec weight_init{Init::Orthogonal, 1.0f, 0.0f, 0.0f};
  InitSpec bias_init{Init::Constant, 1.0f, 0.0f, 0.0f};
};

struct NetSpec {
  std::string name = "net";         // keys the initialiser streams
  std::vector<size_t> input_shape;  // {features} or {height, width, channels}
  bool uint8_input = false;         // pixels: scaled by 1/255 in the first read
  std::vector<LayerSpec> layers;
};

// Convolutions a net starts with (NHWC, VALID), one entry per layer in each
// list: the config keys net.conv_filters, net.conv_kernels, net.conv_strides.
struct ConvStack {
  std::vector<size_t> filters, kernels, strides;
  bool empty() const { return filters.empty(); }
  // InputError naming the key: lists of unequal length or a zero entry, or
  // convolutions on an observation that is not an image (height, width, channels).
  void validate(const std::vector<size_t>& observation_shape, const std::string& env_id) const;
};

// The description builders every algorithm uses.
LayerSpec dense(size_t units, Activation activation);
LayerSpec conv2d(size_t filters, size_t kernel, size_t stride, Activation activation);
// inputs -> hidden layers (one activation) -> a linear output layer.
NetSpec mlp_spec(std::string name, size_t inputs, const std::vector<size_t>& hidden, size_t outputs,
                 Activation hidden_activation);
// MinAtar's DQN net: 10x10xC input, conv 16 3x3 stride 1, fc 128, |A| outputs (ReLU).
NetSpec minatar_spec(std::string name, size_t channels, size_t actions);
// The book's DQN nets on 84x84x4 frames: "smaller" (conv 16 8x8 s4, conv 32
// 4x4 s2, fc 256) or "bigger" (conv 32 8x8 s4, 64 4x4 s2, 64 3x3 s1, fc 512).
NetSpec book_pixel_spec(std::string name, bool bigger, size_t actions);

// The networks the benchmarks time, one list for `lockstep bench kernels` and
// bench/bench_kernels: PPO's CartPole actor and critic, the book's A3C net and
// MinAtar's DQN net, each at the batch and shard size it trains with.
struct BenchNetwork {
  std::string name;
  NetSpec spec;
  size_t batch, shard;
};
std::vector<BenchNetwork> bench_networks();

class Network {
 public:
  // Preallocates everything for batches of up to max_batch samples.
  Network(NetSpec spec, size_t max_batch, size_t shard_size, uint64_t seed);

  const NetSpec& spec() const { return spec_; }
  size_t num_params() const { return params_.size(); }
  size_t input_size() const { return input_size_; }
  size_t output_size() const { return layers_.back().out_width; }
  size_t max_batch() const { return max_batch_; }
  size_t shard_size() const { return shard_size_; }
  std::span<float> params() { return params_; }
  std::span<const float> params() const { return params_; }
  std::span<float> grads() { return grads_; }
  // Offsets of layer l's weights and bias in params() (for tests and tools).
  size_t weight_offset(size_t l) const { return layers_[l].w_offset; }
  size_t bias_offset(size_t l) const { return layers_[l].b_offset; }
  // Layer l's fan-in: its GEMM depth (a convolution's kernel^2 x channels).
  size_t fan_in(size_t l) const { return layers_[l].patch; }

  // Multiply-adds x 2 per sample: forward GEMMs, and forward + backward (dW for
  // every layer, dX for all but the first unless the input gradient is wanted).
  double flops_per_sample(bool with_backward, bool input_grad = false) const;
  // The same count over every pass this net has run (forward, backward,
  // input gradient, JVP) at its batch: what `bench train` divides by the
  // network phases' time. A statistic, in no state and no digest.
  double flops_done() const { return flops_done_; }

  // input: batch x input_size(), row-major. A float input is read in place:
  // keep it unchanged until backward() / jvp() of this forward are done.
  void forward(ThreadPool& pool, const float* input, size_t batch);
  void forward(ThreadPool& pool, const uint8_t* input, size_t batch);
  std::span<const float> output() const;  // batch x output_size() of the last forward
  // Layer l's output of the last forward (batch x its width): the features a
  // head reads besides the output (gSDE's noise).
  std::span<const float> layer_output(size_t l) const {
    return {outputs_[l].data(), batch_ * layers_[l].out_width};
  }
  size_t layer_width(size_t l) const { return layers_[l].out_width; }

  // grads() = d(loss)/d(params) for d_output = d(loss)/d(output) of the last
  // forward (batch x output_size()). With want_input_grad, input_grad() holds
  // d(loss)/d(input) (DDPG's dQ/da); not for uint8 input.
  void backward(ThreadPool& pool, const float* d_output, bool want_input_grad = false);
  std::span<const float> input_grad() const;
  // input_grad() alone, for d_output of the last forward: no parameter
  // gradient is formed and grads() is left as it was (the policy gradients'
  // path through a critic, whose own gradient they do not use).
  void input_gradient(ThreadPool& pool, const float* d_output);

  // The shard-level pieces of forward() and backward() (float input), for a
  // caller that runs several networks in one shard loop, i.e. one parallel
  // region instead of one per network. Call begin_forward, then forward_rows
  // for every shard of the batch; begin_backward, then backward_rows for
  // every shard, then reduce_grads over every range of [0, num_params()).
  void begin_forward(const float* input, size_t batch);
  void forward_rows(size_t begin, size_t end) { forward_shard(input_, begin, end); }
  void begin_backward(const float* d_output, bool want_input_grad, bool want_param_grads = true);
  void backward_rows(size_t shard, size_t begin, size_t end) {
    backward_shard(shard, begin, end, want_input_grad_, want_param_grads_);
  }
  // grads()[begin, end) = the sum of the shards' partials, in shard order.
  void reduce_grads(size_t begin, size_t end);

  // Forward-mode product: tangent = J v, the derivative of the last forward's
  // output along the parameter direction v (num_params()). batch x output_size().
  void jvp(ThreadPool& pool, std::span<const float> direction, std::span<float> tangent);

 private:
  struct Layer {
    LayerSpec spec;
    size_t in_h = 1, in_w = 1, in_c = 0;  // input image (Linear: in_c = features)
    size_t out_h = 1, out_w = 1;          // output image (Linear: 1 x 1)
    size_t positions = 1;                 // out_h * out_w
    size_t patch = 0;                     // GEMM depth: kernel^2 * in_c, or in features
    size_t in_width = 0, out_width = 0;   // per-sample floats in and out
    size_t w_offset = 0, b_offset = 0;
  };
  template <class In>
  void forward_impl(ThreadPool& pool, const In* input, size_t batch);
  template <class In>
  void forward_shard(const In* input, size_t begin, size_t end);
  void backward_shard(size_t shard, size_t begin, size_t end, bool want_input_grad,
                      bool want_param_grads = true);
  void jvp_shard(const float* direction, float* tangent, size_t begin, size_t end);
  size_t shard_slot(size_t begin) const { return begin / shard_size_; }
  double gemm_flops(size_t first_layer) const;  // per sample, layers first_layer.. (x2)
  double backward_flops(bool input_grad, bool param_grads) const;
  // The first layer's float input: the caller's, or the scaled uint8 copy.
  const float* first_input() const { return input_is_uint8_ ? input_copy_.data() : input_; }

  // Packet-aligned (32 bytes with AVX) buffers: 16-byte std::vector storage
  // splits half of the epilogue's 8-float loads and stores across cache lines.
  using Buffer = std::vector<float, Eigen::aligned_allocator<float>>;

  NetSpec spec_;
  size_t max_batch_, shard_size_, input_size_ = 0;
  std::vector<Layer> layers_;
  Buffer params_, grads_;
  std::vector<Buffer> outputs_;   // per layer: max_batch x out_width
  std::vector<Buffer> d_;         // per layer: gradient of its output
  std::vector<Buffer> tangents_;  // per layer: J v of its output
  std::vector<Buffer> cols_;      // per conv layer: im2col rows, max_batch * positions x patch
  Buffer d_input_;                // max_batch x input_size
  Buffer input_copy_;             // scaled float copy of a uint8 input
  std::vector<Buffer> partial_;   // per shard: partial gradient
  std::vector<Buffer> scratch_;   // per shard: dcols / tangent cols
  size_t batch_ = 0;
  bool input_is_uint8_ = false;
  bool want_input_grad_ = false, want_param_grads_ = true;
  const float* input_ = nullptr;     // the last forward's float input
  const float* d_output_ = nullptr;  // the current backward's output gradient
  double flops_done_ = 0;
};

// Networks of one shard size run side by side, one parallel region a pass
// (twin critics): every net's shards are tasks of one loop, so a second
// thread has work even when a batch is a single shard. The bits are each
// net's own, as if run alone.
void forward_together(ThreadPool& pool, std::span<Network* const> nets, const float* input,
                      size_t batch);
// The same with nets[k] on inputs[k] (a DQN target net on s' beside the
// online net on s).
void forward_together(ThreadPool& pool, std::span<Network* const> nets,
                      std::span<const float* const> inputs, size_t batch);
// nets[k]'s backward from d_outputs[k] (of its last forward); with
// want_param_grads, every net's grads() then summed in one more region.
void backward_together(ThreadPool& pool, std::span<Network* const> nets,
                       std::span<const float* const> d_outputs, bool want_input_grad,
                       bool want_param_grads);
// grads() of each net (null entries skipped) from its shards' partials, over
// one index space of all their parameters cut into fixed chunks.
void reduce_grads_together(ThreadPool& pool, std::span<Network* const> nets);

}  // namespace lockstep::kernels
