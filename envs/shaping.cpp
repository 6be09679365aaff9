#include "envs/shaping.h"

#include <cmath>
#include <string>

#include "engine/error.h"

namespace lockstep::envs {

void book_mountain_car_shaping(size_t n, size_t obs_dim, const float* next_obs, double* rewards) {
  for (size_t i = 0; i < n; ++i) {
    const double p = next_obs[i * obs_dim], v = next_obs[i * obs_dim + 1];
    double bonus = 0.0;
    if (p > -0.4) bonus += 5.0 * (p + 0.4);
    if (p > 0.1) bonus += 100.0 * p;
    if (p < -0.7) bonus += 5.0 * (-0.7 - p);
    if (p < 0.3 && std::fabs(v) > 0.02) bonus += 4000.0 * (std::fabs(v) - 0.02);
    rewards[i] += bonus;
  }
}

RewardShaping find_reward_shaping(std::string_view name, std::string_view env_id) {
  if (name == "none" || name.empty()) return nullptr;
  if (name == "book_mountain_car") {
    if (env_id != "MountainCarContinuous-v0" && env_id != "MountainCar-v0")
      throw InputError("wrappers.reward_shaping 'book_mountain_car' is for MountainCar ids, not " +
                       std::string(env_id));
    return book_mountain_car_shaping;
  }
  throw InputError("unknown wrappers.reward_shaping '" + std::string(name) +
                   "' (known: none, book_mountain_car)");
}

}  // namespace lockstep::envs
