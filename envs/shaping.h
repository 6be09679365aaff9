#pragma once
// Reward shaping functions and episode-length curricula for the
// WrappedVectorEnv, by name (config keys wrappers.reward_shaping and
// wrappers.episode_schedule). Training only: evaluation never shapes and
// runs the environment's own time limit.
#include <cstdint>
#include <string_view>

#include "engine/wrappers.h"

namespace lockstep::envs {

// The book's MountainCarContinuous shaping (chapter 7), added to the reward,
// on the next position p and velocity v:
//   +5 (p + 0.4) if p > -0.4;  +100 p if p > 0.1;  +5 (-0.7 - p) if p < -0.7;
//   +4000 (|v| - 0.02) if p < 0.3 and |v| > 0.02.
void book_mountain_car_shaping(const ShapingBatch& batch);

// The book's LunarLander shaping (chapter 6), on steps the environment did
// not end itself (its own ends keep their +-100): the episode ends with
// reward -1 when the lander's y (observation 1, 0 at the pad's height) falls
// below 0, and with -0.5 when it moved less than 1e-4 (the distance between
// its (x, y) before and after the step). The book gives no more than that;
// reading "reward -1" as replacing the step's reward is ours.
void book_lunar_lander_shaping(const ShapingBatch& batch);

// nullptr for "none"; InputError naming the known names otherwise. Checks that
// the shaping fits the environment id.
RewardShaping find_reward_shaping(std::string_view name, std::string_view env_id);

// The book's racing curriculum (chapter 8): episode i (0-based) lasts at most
// 100 steps for i < 100, then 100 + 9 (i - 100) up to episode 200, then
// 1000 + 5 (i - 200); the environment's own time limit caps it.
int64_t book_racing_episode_limit(uint64_t episode);

// The episode-length curriculum of config key wrappers.episode_schedule:
// nullptr for "none"; InputError naming the known names otherwise.
EpisodeLimit find_episode_schedule(std::string_view name);

}  // namespace lockstep::envs
