#pragma once
// Reward shaping functions for the WrappedVectorEnv, by name (config key
// wrappers.reward_shaping). Training only: evaluation never shapes.
#include <string_view>

#include "engine/wrappers.h"

namespace lockstep::envs {

// The book's MountainCarContinuous shaping (chapter 7), added to the reward,
// on the next position p and velocity v:
//   +5 (p + 0.4) if p > -0.4;  +100 p if p > 0.1;  +5 (-0.7 - p) if p < -0.7;
//   +4000 (|v| - 0.02) if p < 0.3 and |v| > 0.02.
void book_mountain_car_shaping(size_t n, size_t obs_dim, const float* next_obs, double* rewards);

// nullptr for "none"; InputError naming the known names otherwise. Checks that
// the shaping fits the environment id.
RewardShaping find_reward_shaping(std::string_view name, std::string_view env_id);

}  // namespace lockstep::envs
