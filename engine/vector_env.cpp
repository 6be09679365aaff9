#include "engine/vector_env.h"

namespace lockstep {

VectorEnv::VectorEnv(EnvSpec spec, size_t num_envs, int max_episode_steps)
    : spec_(std::move(spec)),
      num_envs_(num_envs),
      obs_dim_(spec_.observation_space.flat_size()),
      action_dim_(spec_.action_space.flat_size()),
      max_episode_steps_(max_episode_steps < 0 ? spec_.max_episode_steps : max_episode_steps),
      observations_(num_envs * obs_dim_),
      final_obs_(num_envs * obs_dim_),
      rewards_(num_envs),
      terminated_(num_envs),
      truncated_(num_envs) {
  finished_.reserve(num_envs);
}

}  // namespace lockstep
