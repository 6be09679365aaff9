#include "algos/parameter_average.h"

#include <algorithm>
#include <stdexcept>

namespace lockstep::algos {

ParameterAverage::ParameterAverage(std::vector<BufferView> live, double tau) : tau_(tau) {
  if (!enabled()) return;
  live_ = std::move(live);
  for (const BufferView& v : live_) {
    if (v.dtype != Dtype::Float32) throw std::logic_error(v.name + ": only floats are averaged");
    const auto* values = static_cast<const float*>(v.data);
    average_.emplace_back(values, values + v.count);  // before any update: the initial policy
  }
}

void ParameterAverage::update() {
  if (!enabled()) return;
  const uint64_t n = ++updates_[0];
  const float weight = static_cast<float>(std::max(tau_, 1.0 / static_cast<double>(n)));
  for (size_t b = 0; b < live_.size(); ++b) {
    const auto* live = static_cast<const float*>(live_[b].data);
    std::vector<float>& average = average_[b];
    for (size_t i = 0; i < average.size(); ++i) average[i] += weight * (live[i] - average[i]);
  }
}

void ParameterAverage::append_state(std::vector<BufferView>& views) {
  if (!enabled()) return;
  for (size_t b = 0; b < live_.size(); ++b)
    views.push_back({name_of(live_[b].name), Dtype::Float32, average_[b].data(), average_[b].size(),
                     StatePart::Parameters});
  views.push_back(view_of("average_updates", updates_, StatePart::Rng));
}

}  // namespace lockstep::algos
