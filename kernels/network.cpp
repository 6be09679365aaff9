#include "kernels/network.h"

#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "engine/error.h"
#include "kernels/linear.h"

namespace lockstep::kernels {
namespace {

// linear.cpp's initialiser, from here too: a program may link one without the other.
const bool gemm_blocking_fixed = (fix_gemm_blocking(), true);

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Map = Eigen::Map<RowMatrix>;
using ConstMap = Eigen::Map<const RowMatrix>;

using Row = Eigen::Map<Eigen::Array<float, 1, Eigen::Dynamic>>;
using ConstRow = Eigen::Map<const Eigen::Array<float, 1, Eigen::Dynamic>>;

// dZ = dY * f'(y), f' written in terms of the output y = f(z) + offset (so
// backward needs only what forward stored), in the same row pass that adds dZ
// into d_bias (when given). ReLU at 0 takes the subgradient 0, as PyTorch.
// d_in and d_out may be the same buffer.
void activation_backward(const float* d_in, float* d_out, const float* y, size_t rows, size_t cols,
                         Activation act, float offset, float* d_bias) {
  const auto n = static_cast<Eigen::Index>(cols);
  for (size_t r = 0; r < rows; ++r) {
    const ConstRow dy(d_in + r * cols, n);
    Row dz(d_out + r * cols, n);
    const auto f = ConstRow(y + r * cols, n) - offset;
    switch (act) {
      case Activation::Identity:
        dz = dy;
        break;
      case Activation::ReLU:
        dz = (f > 0.0f).select(dy, 0.0f);
        break;
      case Activation::Tanh:
        dz = dy * (1.0f - f.square());
        break;
      case Activation::ELU:
        dz = dy * (f > 0.0f).select(1.0f, f + 1.0f);
        break;
      case Activation::Sigmoid:
        dz = dy * (f * (1.0f - f));
        break;
      case Activation::Softplus:
        dz = dy * -(-f).expm1();
        break;
    }
    if (d_bias) Row(d_bias, n) += dz;
  }
}

}  // namespace

void ConvStack::validate(const std::vector<size_t>& shape, const std::string& env_id) const {
  if (kernels.size() != filters.size() || strides.size() != filters.size())
    throw InputError(
        "keys 'net.conv_filters', 'net.conv_kernels', 'net.conv_strides': one entry "
        "per convolution in each, got " +
        std::to_string(filters.size()) + ", " + std::to_string(kernels.size()) + " and " +
        std::to_string(strides.size()));
  for (const auto* list : {&filters, &kernels, &strides})
    for (size_t v : *list)
      if (v == 0) throw InputError("key 'net.conv_*': an entry of 0");
  if (!empty() && shape.size() != 3)
    throw InputError(
        "key 'net.conv_filters': convolutions need an image observation (height, "
        "width, channels); " +
        env_id + "'s has " + std::to_string(shape.size()) + " dimension(s)");
  size_t h = empty() ? 0 : shape[0], w = empty() ? 0 : shape[1];
  for (size_t l = 0; l < filters.size(); ++l) {
    if (kernels[l] > h || kernels[l] > w)
      throw InputError("key 'net.conv_kernels': convolution " + std::to_string(l) + "'s kernel " +
                       std::to_string(kernels[l]) + " is larger than its " + std::to_string(h) +
                       "x" + std::to_string(w) + " input (" + env_id + ")");
    h = (h - kernels[l]) / strides[l] + 1;
    w = (w - kernels[l]) / strides[l] + 1;
  }
}

LayerSpec dense(size_t units, Activation activation) {
  LayerSpec l;
  l.units = units;
  l.activation = activation;
  return l;
}

LayerSpec conv2d(size_t filters, size_t kernel, size_t stride, Activation activation) {
  LayerSpec l = dense(filters, activation);
  l.kind = LayerSpec::Kind::Conv2d;
  l.kernel = kernel;
  l.stride = stride;
  return l;
}

NetSpec mlp_spec(std::string name, size_t inputs, const std::vector<size_t>& hidden, size_t outputs,
                 Activation hidden_activation) {
  NetSpec spec;
  spec.name = std::move(name);
  spec.input_shape = {inputs};
  for (size_t units : hidden) spec.layers.push_back(dense(units, hidden_activation));
  spec.layers.push_back(dense(outputs, Activation::Identity));
  return spec;
}

NetSpec minatar_spec(std::string name, size_t channels, size_t actions) {
  NetSpec spec;
  spec.name = std::move(name);
  spec.input_shape = {10, 10, channels};
  spec.layers = {conv2d(16, 3, 1, Activation::ReLU), dense(128, Activation::ReLU),
                 dense(actions, Activation::Identity)};
  return spec;
}

Network::Network(NetSpec spec, size_t max_batch, size_t shard_size, uint64_t seed)
    : spec_(std::move(spec)), max_batch_(max_batch), shard_size_(std::max<size_t>(shard_size, 1)) {
  if (spec_.input_shape.empty()) throw InputError(spec_.name + ": empty input shape");
  if (spec_.layers.empty()) throw InputError(spec_.name + ": no layers");
  if (max_batch_ == 0) throw InputError(spec_.name + ": max_batch must be at least 1");
  bool image = spec_.input_shape.size() == 3;
  if (!image && spec_.input_shape.size() != 1)
    throw InputError(spec_.name + ": input shape must be {features} or {height, width, channels}");
  size_t h = image ? spec_.input_shape[0] : 1, w = image ? spec_.input_shape[1] : 1;
  size_t c = image ? spec_.input_shape[2] : spec_.input_shape[0];
  input_size_ = h * w * c;
  size_t offset = 0;
  for (size_t l = 0; l < spec_.layers.size(); ++l) {
    const LayerSpec& ls = spec_.layers[l];
    const std::string where = spec_.name + " layer " + std::to_string(l);
    if (ls.units == 0) throw InputError(where + ": units must be at least 1");
    Layer layer;
    layer.spec = ls;
    layer.in_h = h;
    layer.in_w = w;
    layer.in_c = c;
    layer.in_width = h * w * c;
    if (ls.kind == LayerSpec::Kind::Conv2d) {
      if (!image)
        throw InputError(
            where + ": a convolution needs an image input (after a linear layer there is none)");
      if (ls.kernel == 0 || ls.stride == 0)
        throw InputError(where + ": kernel and stride must be at least 1");
      if (ls.kernel > h || ls.kernel > w)
        throw InputError(where + ": kernel " + std::to_string(ls.kernel) + " is larger than its " +
                         std::to_string(h) + "x" + std::to_string(w) + " input");
      layer.out_h = (h - ls.kernel) / ls.stride + 1;
      layer.out_w = (w - ls.kernel) / ls.stride + 1;
      layer.patch = ls.kernel * ls.kernel * c;
      h = layer.out_h;
      w = layer.out_w;
      c = ls.units;
    } else {
      layer.patch = layer.in_width;  // flatten
      image = false;
      h = w = 1;
      c = ls.units;
    }
    layer.positions = layer.out_h * layer.out_w;
    layer.out_width = layer.positions * ls.units;
    layer.w_offset = offset;
    offset += layer.patch * ls.units;
    layer.b_offset = offset;
    offset += ls.units;
    layers_.push_back(layer);
  }
  params_.assign(offset, 0.0f);
  grads_.assign(offset, 0.0f);
  for (size_t l = 0; l < layers_.size(); ++l) {
    const Layer& layer = layers_[l];
    RngStream weights = init_stream(seed, spec_.name, static_cast<uint32_t>(l), 0);
    RngStream biases = init_stream(seed, spec_.name, static_cast<uint32_t>(l), 1);
    initialise({&params_[layer.w_offset], layer.patch * layer.spec.units}, layer.patch,
               layer.spec.units, layer.spec.weight_init, weights);
    initialise({&params_[layer.b_offset], layer.spec.units}, layer.patch, layer.spec.units,
               layer.spec.bias_init, biases);
  }
  // Every buffer, for the largest batch, now: nothing is allocated later.
  const size_t shards = ThreadPool::shard_count(max_batch_, shard_size_);
  size_t scratch = 0;
  for (const Layer& layer : layers_) {
    outputs_.emplace_back(max_batch_ * layer.out_width);
    d_.emplace_back(max_batch_ * layer.out_width);
    tangents_.emplace_back(max_batch_ * layer.out_width);
    const bool conv = layer.spec.kind == LayerSpec::Kind::Conv2d;
    cols_.emplace_back(conv ? max_batch_ * layer.positions * layer.patch : 0);
    if (conv)
      scratch =
          std::max(scratch, std::min(shard_size_, max_batch_) * layer.positions * layer.patch);
  }
  d_input_.assign(max_batch_ * input_size_, 0.0f);
  input_copy_.assign(max_batch_ * input_size_, 0.0f);
  partial_.assign(shards, Buffer(params_.size()));
  scratch_.assign(shards, Buffer(scratch));
}

double Network::gemm_flops(size_t first_layer) const {
  double flops = 0;
  for (size_t l = first_layer; l < layers_.size(); ++l) {
    const Layer& L = layers_[l];
    flops += 2.0 * static_cast<double>(L.positions * L.patch * L.spec.units);
  }
  return flops;
}

double Network::backward_flops(bool input_grad, bool param_grads) const {
  return (param_grads ? gemm_flops(0) : 0.0) + gemm_flops(input_grad ? 0 : 1);  // dW, dX
}

double Network::flops_per_sample(bool with_backward, bool input_grad) const {
  return gemm_flops(0) + (with_backward ? backward_flops(input_grad, true) : 0.0);
}

std::span<const float> Network::output() const {
  return {outputs_.back().data(), batch_ * output_size()};
}

std::span<const float> Network::input_grad() const {
  return {d_input_.data(), batch_ * input_size_};
}

void Network::forward(ThreadPool& pool, const float* input, size_t batch) {
  forward_impl(pool, input, batch);
}
void Network::forward(ThreadPool& pool, const uint8_t* input, size_t batch) {
  forward_impl(pool, input, batch);
}

template <class In>
void Network::forward_impl(ThreadPool& pool, const In* input, size_t batch) {
  if (batch == 0 || batch > max_batch_)
    throw InputError(spec_.name + ": batch " + std::to_string(batch) + " is outside [1, " +
                     std::to_string(max_batch_) + "]");
  batch_ = batch;
  input_is_uint8_ = std::is_same_v<In, uint8_t>;
  if constexpr (std::is_same_v<In, float>) input_ = input;
  flops_done_ += static_cast<double>(batch) * gemm_flops(0);
  pool.for_each_shard(batch, shard_size_,
                      [&](size_t, size_t begin, size_t end) { forward_shard(input, begin, end); });
}

void Network::begin_forward(const float* input, size_t batch) {
  if (batch == 0 || batch > max_batch_)
    throw InputError(spec_.name + ": batch " + std::to_string(batch) + " is outside [1, " +
                     std::to_string(max_batch_) + "]");
  batch_ = batch;
  input_is_uint8_ = false;
  input_ = input;
  flops_done_ += static_cast<double>(batch) * gemm_flops(0);
}

// im2col of samples [begin, end) of an NHWC image batch into `cols`, which
// points at sample `begin`'s first row (row = (sample - begin) * positions +
// oy * out_w + ox; column = (ky * k + kx) * C + c).
template <class In>
static void im2col(const In* images, size_t image_width, size_t in_w, size_t channels, size_t out_h,
                   size_t out_w, size_t kernel, size_t stride, size_t begin, size_t end,
                   float scale, float* cols) {
  const size_t patch = kernel * kernel * channels;
  for (size_t b = begin; b < end; ++b) {
    const In* image = images + b * image_width;
    for (size_t oy = 0; oy < out_h; ++oy)
      for (size_t ox = 0; ox < out_w; ++ox) {
        float* row = cols + (((b - begin) * out_h + oy) * out_w + ox) * patch;
        for (size_t ky = 0; ky < kernel; ++ky) {
          const In* src = image + ((oy * stride + ky) * in_w + ox * stride) * channels;
          float* dst = row + ky * kernel * channels;
          for (size_t k = 0; k < kernel * channels; ++k)
            dst[k] = static_cast<float>(src[k]) * scale;
        }
      }
  }
}

template <class In>
void Network::forward_shard(const In* input, size_t begin, size_t end) {
  const size_t n = end - begin;
  const float scale = std::is_same_v<In, uint8_t> ? 1.0f / 255.0f : 1.0f;
  for (size_t l = 0; l < layers_.size(); ++l) {
    const Layer& L = layers_[l];
    const size_t units = L.spec.units, rows = n * L.positions;
    const float* x;
    if (L.spec.kind == LayerSpec::Kind::Conv2d) {
      float* cols = cols_[l].data() + begin * L.positions * L.patch;
      if (l == 0)
        im2col(input, L.in_width, L.in_w, L.in_c, L.out_h, L.out_w, L.spec.kernel, L.spec.stride,
               begin, end, scale, cols);
      else
        im2col(outputs_[l - 1].data(), L.in_width, L.in_w, L.in_c, L.out_h, L.out_w, L.spec.kernel,
               L.spec.stride, begin, end, 1.0f, cols);
      x = cols;
    } else if (l == 0) {
      if constexpr (std::is_same_v<In, float>) {
        x = input + begin * input_size_;  // read in place
      } else {
        float* copy = input_copy_.data() + begin * input_size_;
        for (size_t k = 0; k < n * input_size_; ++k)
          copy[k] = static_cast<float>(input[begin * input_size_ + k]) * scale;
        x = copy;
      }
    } else {
      x = outputs_[l - 1].data() + begin * L.in_width;
    }
    fused_linear(x, &params_[L.w_offset], &params_[L.b_offset],
                 outputs_[l].data() + begin * L.out_width, rows, L.patch, units, L.spec.activation,
                 L.spec.offset);
  }
}

void Network::begin_backward(const float* d_output, bool want_input_grad, bool want_param_grads) {
  if (batch_ == 0) throw InputError(spec_.name + ": backward before forward");
  if (want_input_grad && input_is_uint8_)
    throw InputError(spec_.name + ": no input gradient for uint8 input");
  d_output_ = d_output;
  want_input_grad_ = want_input_grad;
  want_param_grads_ = want_param_grads;
  flops_done_ += static_cast<double>(batch_) * backward_flops(want_input_grad, want_param_grads);
}

void Network::reduce_grads(size_t begin, size_t end) {
  const size_t shards = ThreadPool::shard_count(batch_, shard_size_);
  for (size_t i = begin; i < end; ++i) grads_[i] = partial_[0][i];
  for (size_t s = 1; s < shards; ++s)
    for (size_t i = begin; i < end; ++i) grads_[i] += partial_[s][i];
}

void Network::backward(ThreadPool& pool, const float* d_output, bool want_input_grad) {
  begin_backward(d_output, want_input_grad);
  pool.for_each_shard(batch_, shard_size_, [&](size_t shard, size_t begin, size_t end) {
    backward_shard(shard, begin, end, want_input_grad);
  });
  // Parallel over parameter ranges, so the order never depends on threads.
  pool.for_each_shard(params_.size(), 4096,
                      [&](size_t, size_t begin, size_t end) { reduce_grads(begin, end); });
}

void Network::input_gradient(ThreadPool& pool, const float* d_output) {
  begin_backward(d_output, true, false);
  pool.for_each_shard(batch_, shard_size_, [&](size_t shard, size_t begin, size_t end) {
    backward_shard(shard, begin, end, true, false);
  });
}

namespace {

// The one shard loop over several nets' shards: fn(net, shard, begin, end).
template <class Fn>
void for_each_net_shard(ThreadPool& pool, std::span<Network* const> nets, size_t batch, Fn&& fn) {
  const size_t shard_size = nets.front()->shard_size();
  for (const Network* net : nets)
    if (net->shard_size() != shard_size)
      throw std::logic_error("networks run together need one shard size");
  const size_t shards = ThreadPool::shard_count(batch, shard_size);
  pool.for_each_shard(nets.size() * shards, 1, [&](size_t task, size_t, size_t) {
    const size_t shard = task % shards;
    fn(*nets[task / shards], shard, shard * shard_size, std::min(batch, (shard + 1) * shard_size));
  });
}

}  // namespace

void forward_together(ThreadPool& pool, std::span<Network* const> nets, const float* input,
                      size_t batch) {
  for (Network* net : nets) net->begin_forward(input, batch);
  for_each_net_shard(pool, nets, batch, [](Network& net, size_t, size_t begin, size_t end) {
    net.forward_rows(begin, end);
  });
}

void forward_together(ThreadPool& pool, std::span<Network* const> nets,
                      std::span<const float* const> inputs, size_t batch) {
  if (inputs.size() != nets.size()) throw std::logic_error("one input per network");
  for (size_t k = 0; k < nets.size(); ++k) nets[k]->begin_forward(inputs[k], batch);
  for_each_net_shard(pool, nets, batch, [](Network& net, size_t, size_t begin, size_t end) {
    net.forward_rows(begin, end);
  });
}

void backward_together(ThreadPool& pool, std::span<Network* const> nets,
                       std::span<const float* const> d_outputs, bool want_input_grad,
                       bool want_param_grads) {
  for (size_t k = 0; k < nets.size(); ++k)
    nets[k]->begin_backward(d_outputs[k], want_input_grad, want_param_grads);
  // Every net of one forward_together holds the same batch.
  const size_t batch = nets.front()->output().size() / nets.front()->output_size();
  for_each_net_shard(pool, nets, batch, [](Network& net, size_t shard, size_t begin, size_t end) {
    net.backward_rows(shard, begin, end);
  });
  if (want_param_grads) reduce_grads_together(pool, nets);
}

void reduce_grads_together(ThreadPool& pool, std::span<Network* const> nets) {
  size_t total = 0;
  for (const Network* net : nets) total += net ? net->num_params() : 0;
  pool.for_each_shard(total, 4096, [&](size_t, size_t begin, size_t end) {
    size_t offset = 0;
    for (Network* net : nets) {
      if (!net) continue;
      const size_t n = net->num_params();
      const size_t lo = std::max(begin, offset), hi = std::min(end, offset + n);
      if (lo < hi) net->reduce_grads(lo - offset, hi - offset);
      offset += n;
    }
  });
}

void Network::backward_shard(size_t shard, size_t begin, size_t end, bool want_input_grad,
                             bool want_param_grads) {
  const size_t n = end - begin;
  Buffer& partial = partial_[shard];
  if (want_param_grads) std::fill(partial.begin(), partial.end(), 0.0f);
  for (size_t l = layers_.size(); l-- > 0;) {
    const Layer& L = layers_[l];
    const size_t units = L.spec.units, rows = n * L.positions;
    float* d = d_[l].data() + begin * L.out_width;
    const float* y = outputs_[l].data() + begin * L.out_width;
    // The last layer reads the caller's d_output directly (no copy).
    const float* d_in = l + 1 == layers_.size() ? d_output_ + begin * L.out_width : d;
    activation_backward(d_in, d, y, rows, units, L.spec.activation, L.spec.offset,
                        want_param_grads ? &partial[L.b_offset] : nullptr);
    const bool conv = L.spec.kind == LayerSpec::Kind::Conv2d;
    const float* x = conv ? cols_[l].data() + begin * L.positions * L.patch
                          : (l == 0 ? first_input() + begin * input_size_
                                    : outputs_[l - 1].data() + begin * L.in_width);
    const ConstMap dz(d, rows, units);
    if (want_param_grads)
      Map(&partial[L.w_offset], L.patch, units).noalias() +=
          ConstMap(x, rows, L.patch).transpose() * dz;
    if (l == 0 && !want_input_grad) break;
    float* dx =
        l == 0 ? d_input_.data() + begin * input_size_ : d_[l - 1].data() + begin * L.in_width;
    const ConstMap w(&params_[L.w_offset], L.patch, units);
    if (!conv) {
      Map(dx, n, L.patch).noalias() = dz * w.transpose();
      continue;
    }
    // Convolution: dcols = dZ W^T, then scatter-add the patches back (col2im).
    float* dcols = scratch_[shard].data();
    Map(dcols, rows, L.patch).noalias() = dz * w.transpose();
    std::fill(dx, dx + n * L.in_width, 0.0f);
    const size_t k = L.spec.kernel, s = L.spec.stride, c = L.in_c;
    for (size_t b = 0; b < n; ++b)
      for (size_t oy = 0; oy < L.out_h; ++oy)
        for (size_t ox = 0; ox < L.out_w; ++ox) {
          const float* row = dcols + ((b * L.out_h + oy) * L.out_w + ox) * L.patch;
          for (size_t ky = 0; ky < k; ++ky) {
            float* dst = dx + b * L.in_width + ((oy * s + ky) * L.in_w + ox * s) * c;
            const float* src = row + ky * k * c;
            for (size_t q = 0; q < k * c; ++q) dst[q] += src[q];
          }
        }
  }
}

void Network::jvp(ThreadPool& pool, std::span<const float> direction, std::span<float> tangent) {
  if (batch_ == 0) throw InputError(spec_.name + ": jvp before forward");
  if (direction.size() != params_.size() || tangent.size() != batch_ * output_size())
    throw InputError(spec_.name + ": jvp takes a direction of " + std::to_string(params_.size()) +
                     " and a tangent of " + std::to_string(batch_ * output_size()) + " floats");
  // x V_W for every layer, dx W for all but the first (its input has no tangent).
  flops_done_ += static_cast<double>(batch_) * (gemm_flops(0) + gemm_flops(1));
  pool.for_each_shard(batch_, shard_size_, [&](size_t, size_t begin, size_t end) {
    jvp_shard(direction.data(), tangent.data(), begin, end);
  });
}

// Tangent of z = x W + b along (V_W, V_b): dz = dx W + x V_W + V_b; of y = f(z): f'(z) dz.
void Network::jvp_shard(const float* direction, float* tangent, size_t begin, size_t end) {
  const size_t n = end - begin;
  for (size_t l = 0; l < layers_.size(); ++l) {
    const Layer& L = layers_[l];
    const size_t units = L.spec.units, rows = n * L.positions;
    const bool conv = L.spec.kind == LayerSpec::Kind::Conv2d;
    const float* x = conv ? cols_[l].data() + begin * L.positions * L.patch
                          : (l == 0 ? first_input() + begin * input_size_
                                    : outputs_[l - 1].data() + begin * L.in_width);
    float* t = (l + 1 == layers_.size() ? tangent : tangents_[l].data()) + begin * L.out_width;
    Map tz(t, rows, units);
    tz.noalias() = ConstMap(x, rows, L.patch) * ConstMap(direction + L.w_offset, L.patch, units);
    if (l > 0) {
      const float* t_in = tangents_[l - 1].data() + begin * L.in_width;
      if (conv) {
        float* tcols = scratch_[shard_slot(begin)].data();
        im2col(tangents_[l - 1].data(), L.in_width, L.in_w, L.in_c, L.out_h, L.out_w, L.spec.kernel,
               L.spec.stride, begin, end, 1.0f, tcols);
        tz.noalias() +=
            ConstMap(tcols, rows, L.patch) * ConstMap(&params_[L.w_offset], L.patch, units);
      } else {
        tz.noalias() += ConstMap(t_in, n, L.patch) * ConstMap(&params_[L.w_offset], L.patch, units);
      }
    }
    // t = (tz + V_b) * f'(y): the bias tangent, then the same derivative pass
    // as backward (without its bias sum).
    for (size_t r = 0; r < rows; ++r)
      Row(t + r * units, static_cast<Eigen::Index>(units)) +=
          ConstRow(direction + L.b_offset, static_cast<Eigen::Index>(units));
    activation_backward(t, t, outputs_[l].data() + begin * L.out_width, rows, units,
                        L.spec.activation, L.spec.offset, nullptr);
  }
}

NetSpec book_pixel_spec(std::string name, bool bigger, size_t actions) {
  NetSpec spec;
  spec.name = std::move(name);
  spec.input_shape = {84, 84, 4};
  if (bigger)
    spec.layers = {conv2d(32, 8, 4, Activation::ReLU), conv2d(64, 4, 2, Activation::ReLU),
                   conv2d(64, 3, 1, Activation::ReLU), dense(512, Activation::ReLU)};
  else
    spec.layers = {conv2d(16, 8, 4, Activation::ReLU), conv2d(32, 4, 2, Activation::ReLU),
                   dense(256, Activation::ReLU)};
  spec.layers.push_back(dense(actions, Activation::Identity));
  return spec;
}

std::vector<BenchNetwork> bench_networks() {
  // MinAtar's DQN net: 10x10x4 input, conv 16 3x3 stride 1, fc 128, 3 actions.
  return {
      {"ppo actor 4-64-64-2 tanh", mlp_spec("actor", 4, {64, 64}, 2, Activation::Tanh), 4096, 256},
      {"ppo critic 4-64-64-1 tanh", mlp_spec("critic", 4, {64, 64}, 1, Activation::Tanh), 4096,
       256},
      {"a3c 8-256-128-4 elu", mlp_spec("a3c", 8, {256, 128}, 4, Activation::ELU), 4096, 256},
      {"minatar conv16-3x3 fc128", minatar_spec("minatar", 4, 3), 32, 32},
      {"minatar conv16-3x3 fc128", minatar_spec("minatar", 4, 3), 256, 64},
      // The book's DQN nets on the pixel pipeline's 84x84x4 (ReLU; 3 actions).
      {"book smaller net 84x84x4", book_pixel_spec("smaller", false, 3), 32, 32},
      {"book bigger net 84x84x4", book_pixel_spec("bigger", true, 3), 32, 32},
      // DQN's latency-bound updates: CleanRL's CartPole net and RL Zoo's.
      {"dqn 4-120-84-2 relu (CleanRL)", mlp_spec("dqn", 4, {120, 84}, 2, Activation::ReLU), 128,
       256},
      {"dqn 4-256-256-2 relu (RL Zoo)", mlp_spec("dqn", 4, {256, 256}, 2, Activation::ReLU), 64,
       64},
  };
}

}  // namespace lockstep::kernels
