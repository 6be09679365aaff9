#include "kernels/init.h"

#include <Eigen/Dense>
#include <cmath>

#define XXH_STATIC_LINKING_ONLY
#include <xxhash.h>

#include "engine/error.h"

namespace lockstep::kernels {

Init parse_init(const std::string& name) {
  if (name == "xavier_uniform") return Init::XavierUniform;
  if (name == "xavier_normal") return Init::XavierNormal;
  if (name == "he") return Init::He;
  if (name == "orthogonal") return Init::Orthogonal;
  if (name == "uniform") return Init::Uniform;
  if (name == "constant") return Init::Constant;
  throw InputError("unknown initialiser '" + name +
                   "' (known: xavier_uniform, xavier_normal, he, orthogonal, uniform, constant)");
}

RngStream init_stream(uint64_t seed, const std::string& network, uint32_t layer, uint32_t part) {
  const uint64_t name_hash = XXH3_64bits(network.data(), network.size());
  const auto index =
      static_cast<uint32_t>(name_hash ^ (name_hash >> 32)) ^ (layer * 2654435761u) ^ part;
  return RngStream(seed, StreamPurpose::Init, index);
}

void initialise(std::span<float> values, size_t fan_in, size_t fan_out, const InitSpec& spec,
                RngStream& rng) {
  switch (spec.kind) {
    case Init::XavierUniform: {
      const double a = spec.gain * std::sqrt(6.0 / static_cast<double>(fan_in + fan_out));
      for (float& v : values) v = static_cast<float>(rng.uniform(-a, a));
      return;
    }
    case Init::XavierNormal: {
      const double std = spec.gain * std::sqrt(2.0 / static_cast<double>(fan_in + fan_out));
      for (float& v : values) v = static_cast<float>(std * rng.normal());
      return;
    }
    case Init::He: {
      const double std = std::sqrt(2.0 / static_cast<double>(fan_in));
      for (float& v : values) v = static_cast<float>(std * rng.normal());
      return;
    }
    case Init::Uniform:
      for (float& v : values) v = static_cast<float>(rng.uniform(spec.low, spec.high));
      return;
    case Init::Constant:
      for (float& v : values) v = spec.low;
      return;
    case Init::Orthogonal: {
      // As torch.nn.init.orthogonal_ on the [fan_out, fan_in] weight: QR of a
      // Gaussian matrix with more rows than columns, signs fixed by diag(R).
      const size_t rows = fan_out, cols = values.size() / fan_out;
      const bool transpose = rows < cols;
      const size_t tall = transpose ? cols : rows, wide = transpose ? rows : cols;
      Eigen::MatrixXd gaussian(tall, wide);
      for (Eigen::Index c = 0; c < gaussian.cols(); ++c)
        for (Eigen::Index r = 0; r < gaussian.rows(); ++r) gaussian(r, c) = rng.normal();
      Eigen::HouseholderQR<Eigen::MatrixXd> qr(gaussian);
      Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(tall, wide);
      const Eigen::MatrixXd r = qr.matrixQR().topRows(wide).triangularView<Eigen::Upper>();
      for (Eigen::Index c = 0; c < q.cols(); ++c)
        if (r(c, c) < 0) q.col(c) *= -1.0;
      // weight[o][i] (PyTorch layout) is stored at values[i * fan_out + o].
      for (size_t o = 0; o < rows; ++o)
        for (size_t i = 0; i < cols; ++i) {
          const double w = transpose ? q(i, o) : q(o, i);
          values[i * fan_out + o] = static_cast<float>(spec.gain * w);
        }
      return;
    }
  }
}

}  // namespace lockstep::kernels
