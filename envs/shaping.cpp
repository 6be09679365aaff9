#include "envs/shaping.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "engine/error.h"

namespace lockstep::envs {

void book_mountain_car_shaping(const ShapingBatch& b) {
  for (size_t i = 0; i < b.n; ++i) {
    const double p = b.next_obs[i * b.obs_dim], v = b.next_obs[i * b.obs_dim + 1];
    double bonus = 0.0;
    if (p > -0.4) bonus += 5.0 * (p + 0.4);
    if (p > 0.1) bonus += 100.0 * p;
    if (p < -0.7) bonus += 5.0 * (-0.7 - p);
    if (p < 0.3 && std::fabs(v) > 0.02) bonus += 4000.0 * (std::fabs(v) - 0.02);
    b.rewards[i] += bonus;
  }
}

void book_lunar_lander_shaping(const ShapingBatch& b) {
  constexpr double kBelowPad = -1.0, kStuck = -0.5, kMinMove = 1e-4;
  for (size_t i = 0; i < b.n; ++i) {
    if (b.ended[i]) continue;
    const float* before = &b.obs[i * b.obs_dim];
    const float* after = &b.next_obs[i * b.obs_dim];
    if (after[1] < 0.0f) {
      b.rewards[i] = kBelowPad;
      b.end[i] = 1;
    } else if (std::hypot(static_cast<double>(after[0]) - before[0],
                          static_cast<double>(after[1]) - before[1]) < kMinMove) {
      b.rewards[i] = kStuck;
      b.end[i] = 1;
    }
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
  if (name == "book_lunar_lander") {
    if (env_id != "LunarLander-v3" && env_id != "LunarLanderContinuous-v3")
      throw InputError("wrappers.reward_shaping 'book_lunar_lander' is for LunarLander ids, not " +
                       std::string(env_id));
    return book_lunar_lander_shaping;
  }
  throw InputError("unknown wrappers.reward_shaping '" + std::string(name) +
                   "' (known: none, book_mountain_car, book_lunar_lander)");
}

int64_t book_racing_episode_limit(uint64_t episode) {
  const auto i = static_cast<int64_t>(std::min<uint64_t>(episode, uint64_t{1} << 40));
  if (i < 100) return 100;
  if (i < 200) return 100 + 9 * (i - 100);
  return 1000 + 5 * (i - 200);
}

EpisodeLimit find_episode_schedule(std::string_view name) {
  if (name == "none" || name.empty()) return nullptr;
  if (name == "book_racing") return book_racing_episode_limit;
  throw InputError("unknown wrappers.episode_schedule '" + std::string(name) +
                   "' (known: none, book_racing)");
}

}  // namespace lockstep::envs
