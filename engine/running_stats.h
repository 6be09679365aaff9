#pragma once
// Running mean and variance of a vector quantity, merged batch by batch with
// Chan et al.'s formula exactly as Gymnasium's RunningMeanStd (float64, an
// initial count of 1e-4, population variance). Batch moments are summed in
// row order, so the statistics depend only on the data. They are training
// state: exposed as buffers for checkpoints and digests.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "engine/state.h"

namespace lockstep {

class RunningMeanStd {
 public:
  explicit RunningMeanStd(size_t dim = 0)
      : mean_(dim, 0.0), var_(dim, 1.0), count_(1, 1e-4), batch_mean_(dim), batch_var_(dim) {}

  size_t dim() const { return mean_.size(); }
  const std::vector<double>& mean() const { return mean_; }
  const std::vector<double>& var() const { return var_; }
  double count() const { return count_[0]; }

  // rows x dim() values, row-major; T is float or double.
  template <class T>
  void update(const T* values, size_t rows) {
    if (rows == 0) return;
    const size_t d = dim();
    for (size_t k = 0; k < d; ++k) batch_mean_[k] = batch_var_[k] = 0.0;
    for (size_t r = 0; r < rows; ++r)
      for (size_t k = 0; k < d; ++k) batch_mean_[k] += static_cast<double>(values[r * d + k]);
    const double n = static_cast<double>(rows);
    for (size_t k = 0; k < d; ++k) batch_mean_[k] /= n;
    for (size_t r = 0; r < rows; ++r)
      for (size_t k = 0; k < d; ++k) {
        const double dev = static_cast<double>(values[r * d + k]) - batch_mean_[k];
        batch_var_[k] += dev * dev;
      }
    const double total = count_[0] + n;
    for (size_t k = 0; k < d; ++k) {
      const double delta = batch_mean_[k] - mean_[k];
      const double m2 = var_[k] * count_[0] + batch_var_[k] + delta * delta * count_[0] * n / total;
      mean_[k] += delta * n / total;
      var_[k] = m2 / total;
    }
    count_[0] = total;
  }

  // Adds another set of statistics (Chan et al.'s parallel formula); an
  // empty one (count 0) changes nothing.
  void merge(const RunningMeanStd& other) {
    const double n = other.count();
    if (n == 0) return;
    const double total = count_[0] + n;
    for (size_t k = 0; k < dim(); ++k) {
      const double delta = other.mean_[k] - mean_[k];
      const double m2 =
          var_[k] * count_[0] + other.var_[k] * n + delta * delta * count_[0] * n / total;
      mean_[k] += delta * n / total;
      var_[k] = m2 / total;
    }
    count_[0] = total;
  }

  // Empty statistics (count 0), to gather a batch's moments for merge().
  void clear() {
    for (size_t k = 0; k < dim(); ++k) mean_[k] = var_[k] = 0.0;
    count_[0] = 0.0;
  }

  // Another's statistics, without allocating (the dims must agree).
  void assign(const RunningMeanStd& other) {
    std::copy(other.mean_.begin(), other.mean_.end(), mean_.begin());
    std::copy(other.var_.begin(), other.var_.end(), var_.begin());
    count_[0] = other.count_[0];
  }

  // (x - mean) / sqrt(var + eps), clipped to [-clip, clip] (clip <= 0: none).
  void normalize(float* values, size_t rows, double clip, double eps = 1e-8) {
    const size_t d = dim();
    for (size_t k = 0; k < d; ++k) batch_var_[k] = std::sqrt(var_[k] + eps);  // scratch: the scale
    for (size_t r = 0; r < rows; ++r)
      for (size_t k = 0; k < d; ++k) {
        double z = (static_cast<double>(values[r * d + k]) - mean_[k]) / batch_var_[k];
        if (clip > 0) z = std::fmin(std::fmax(z, -clip), clip);
        values[r * d + k] = static_cast<float>(z);
      }
  }

  void append_state(const std::string& prefix, std::vector<BufferView>& out) {
    out.push_back(view_of(prefix + "_mean", mean_, StatePart::Environment));
    out.push_back(view_of(prefix + "_var", var_, StatePart::Environment));
    out.push_back(view_of(prefix + "_count", count_, StatePart::Environment));
  }

 private:
  std::vector<double> mean_, var_, count_;
  std::vector<double> batch_mean_, batch_var_;  // scratch: update() never allocates
};

}  // namespace lockstep
