// TD3 (Fujimoto et al. 2018; CleanRL's td3_continuous_action.py semantics):
// DDPG's trainer (algos/ddpg.cpp) with TD3's three changes, which are its
// keys under [td3]: twin critics, the target taking the smaller of the two
// target critics' values (twin_targets); target policy smoothing, clipped
// Gaussian noise on the target action (smoothed_target_actions); and the
// actor and targets updated every second critic step.
#include <algorithm>

#include "algos/ddpg.h"
#include "engine/rng.h"

namespace lockstep::algos {

DdpgConfig td3_defaults() {
  DdpgConfig c;
  c.table = "td3";
  c.twin_critics = true;
  c.target_noise = 0.2;  // CleanRL's policy_noise
  c.target_noise_clip = 0.5;
  c.loop.policy_every = 2;
  return c;
}

void smoothed_target_actions(std::span<const float> raw, std::span<const float> scale,
                             std::span<const float> bias, const Space& box, double sigma,
                             double clip, uint64_t seed, uint64_t update,
                             std::span<float> actions) {
  const size_t ad = scale.size();
  RngStream rng(seed, StreamPurpose::TargetNoise, static_cast<uint32_t>(update >> 32),
                (update & 0xFFFFFFFFull) << 32);
  for (size_t j = 0; j < raw.size(); ++j) {
    const size_t k = j % ad;
    const double noise = std::clamp(sigma * rng.normal(), -clip, clip);
    actions[j] = static_cast<float>(
        std::clamp(scale[k] * (raw[j] + noise) + bias[k], box.low[k], box.high[k]));
  }
}

void twin_targets(std::span<const float> q1, std::span<const float> q2,
                  std::span<const float> returns, std::span<const float> discounts,
                  std::span<float> targets) {
  for (size_t b = 0; b < targets.size(); ++b)
    targets[b] = returns[b] + discounts[b] * std::min(q1[b], q2[b]);
}

std::unique_ptr<AlgorithmConfig> new_td3_config() {
  return new_ddpg_config(td3_defaults());
}

}  // namespace lockstep::algos
