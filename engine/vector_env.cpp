#include "engine/vector_env.h"

#include "engine/error.h"

#include <algorithm>

namespace lockstep {

VectorEnv::VectorEnv(EnvSpec spec, size_t num_envs, int max_episode_steps, bool float_observations)
    : spec_(std::move(spec)),
      num_envs_(num_envs),
      obs_dim_(spec_.observation_space.flat_size()),
      action_dim_(spec_.action_space.flat_size()),
      max_episode_steps_(max_episode_steps < 0 ? spec_.max_episode_steps : max_episode_steps),
      observations_(observation_dtype() != Dtype::UInt8 || float_observations ? num_envs * obs_dim_
                                                                              : 0),
      final_obs_(observations_.size()),
      obs_u8_(observation_dtype() == Dtype::UInt8 ? num_envs * obs_dim_ : 0),
      final_obs_u8_(obs_u8_.size()),
      rewards_(num_envs),
      terminated_(num_envs),
      truncated_(num_envs) {
  finished_.reserve(num_envs);
}

void VectorEnv::end_episodes(std::span<const uint8_t>, bool) {
  throw InputError(spec_.id + ": this environment pipeline cannot end episodes early");
}

void VectorEnv::copy_step_results(const VectorEnv& inner) {
  std::copy(inner.rewards().begin(), inner.rewards().end(), rewards_.begin());
  std::copy(inner.terminated().begin(), inner.terminated().end(), terminated_.begin());
  std::copy(inner.truncated().begin(), inner.truncated().end(), truncated_.begin());
  finished_.assign(inner.finished_episodes().begin(), inner.finished_episodes().end());
}

}  // namespace lockstep
