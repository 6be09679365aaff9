#include "engine/wrappers.h"

#include <algorithm>
#include <cstring>
#include <type_traits>

#include "engine/error.h"
#include "engine/rng.h"

namespace lockstep {

WrappedVectorEnv::WrappedVectorEnv(std::unique_ptr<VectorEnv> inner, const WrapperOptions& options)
    : VectorEnv(inner->spec(), inner->num_envs(), inner->max_episode_steps(),
                !inner->observations().empty()),
      inner_(std::move(inner)),
      options_(options),
      episode_step_(num_envs_, 0),
      noise_counter_(num_envs_, 0),
      next_obs_(num_envs_ * obs_dim_),
      obs_before_(options.shaping ? num_envs_ * obs_dim_ : 0),
      ended_(options.shaping ? num_envs_ : 0),
      end_(options.shaping ? num_envs_ : 0),
      episode_index_(options.episode_limit ? num_envs_ : 0),
      limit_end_(options.episode_limit ? num_envs_ : 0) {
  if (options_.action_every < 1) throw InputError("wrappers.action_every must be at least 1");
  if (options_.action_noise < 0) throw InputError("wrappers.action_noise must not be negative");
  if (options_.action_noise > 0 && spec_.action_space.is_discrete())
    throw InputError("wrappers.action_noise needs a continuous action space; " + spec_.id +
                     " is discrete");
  if (spec_.action_space.is_discrete())
    int_actions_.resize(num_envs_);
  else
    float_actions_.resize(num_envs_ * action_dim_);
  if (options_.clip_actions) clipped_actions_.resize(float_actions_.size());
  SoaArray<float>().swap(observations_);  // observations() passes the inner env's through
}

void WrappedVectorEnv::copy_outputs() {
  std::copy(inner_->observations_u8().begin(), inner_->observations_u8().end(), obs_u8_.begin());
  // Final observations are meaningful only in the rows whose episode ended.
  const auto final_obs = inner_->final_observations();
  const auto final_u8 = inner_->final_observations_u8();
  for (const EpisodeEnd& e : inner_->finished_episodes()) {
    const size_t row = e.instance * obs_dim_;
    if (!final_obs.empty()) std::copy_n(&final_obs[row], obs_dim_, &final_obs_[row]);
    if (!final_u8.empty()) std::copy_n(&final_u8[row], obs_dim_, &final_obs_u8_[row]);
  }
  copy_step_results(*inner_);
}

void WrappedVectorEnv::reset(uint64_t seed) {
  inner_->reset(seed);
  std::fill(episode_step_.begin(), episode_step_.end(), 0);
  std::fill(noise_counter_.begin(), noise_counter_.end(), 0);
  std::fill(episode_index_.begin(), episode_index_.end(), 0);
  std::fill(int_actions_.begin(), int_actions_.end(), 0);
  std::fill(float_actions_.begin(), float_actions_.end(), 0.0f);
  copy_outputs();
}

template <class Action>
void WrappedVectorEnv::step_impl(std::span<const Action> actions, std::vector<Action>& executed) {
  if (actions.size() != executed.size())
    throw InputError("expected " + std::to_string(executed.size()) + " actions, got " +
                     std::to_string(actions.size()));
  const size_t d = action_dim_;
  for (size_t i = 0; i < num_envs_; ++i) {
    if (episode_step_[i] % options_.action_every == 0)
      std::copy_n(actions.data() + i * d, d, executed.data() + i * d);
  }
  if constexpr (std::is_same_v<Action, float>) {
    if (options_.action_noise > 0) {
      const Space& box = spec_.action_space;
      for (size_t i = 0; i < num_envs_; ++i) {
        RngStream noise(options_.noise_seed, StreamPurpose::ActionNoise, static_cast<uint32_t>(i),
                        noise_counter_[i]);
        for (size_t k = 0; k < d; ++k) {
          const double a = executed[i * d + k] + options_.action_noise * noise.normal();
          executed[i * d + k] = static_cast<float>(std::clamp(a, box.low[k], box.high[k]));
        }
        noise_counter_[i] = noise.counter;
      }
    }
  }
  if (options_.shaping) {
    const auto before = observations();
    std::copy(before.begin(), before.end(), obs_before_.begin());
  }
  if constexpr (std::is_same_v<Action, float>) {
    if (options_.clip_actions) {
      const Space& box = spec_.action_space;
      for (size_t i = 0; i < num_envs_; ++i)
        for (size_t k = 0; k < d; ++k)
          clipped_actions_[i * d + k] = static_cast<float>(
              std::clamp(static_cast<double>(executed[i * d + k]), box.low[k], box.high[k]));
      inner_->step(std::span<const float>(clipped_actions_));
    } else {
      inner_->step(std::span<const float>(executed));
    }
  } else {
    inner_->step(std::span<const Action>(executed));
  }
  copy_outputs();
  for (size_t i = 0; i < num_envs_; ++i)
    episode_step_[i] = terminated_[i] || truncated_[i] ? 0 : episode_step_[i] + 1;
  if (options_.shaping) {
    const auto after = observations();
    std::copy(after.begin(), after.end(), next_obs_.begin());
    for (size_t i = 0; i < num_envs_; ++i) {
      ended_[i] = terminated_[i] || truncated_[i];
      if (ended_[i])
        std::memcpy(&next_obs_[i * obs_dim_], &final_obs_[i * obs_dim_], obs_dim_ * sizeof(float));
    }
    std::fill(end_.begin(), end_.end(), 0);
    options_.shaping({num_envs_, obs_dim_, obs_before_.data(), next_obs_.data(), ended_.data(),
                      rewards_.data(), end_.data()});
    end_episodes_by_shaping();
  }
  if (options_.episode_limit) end_episodes_by_limit();
  if (options_.reward_scale != 1.0)
    for (double& r : rewards_) r *= options_.reward_scale;
}

// The inner env ends the episodes shaping asked to end (those that did not
// end in the step); their new observations, final observations and
// episode records come back, the shaped rewards stay.
void WrappedVectorEnv::end_episodes_by_shaping() {
  bool any = false;
  for (size_t i = 0; i < num_envs_; ++i) {
    end_[i] = end_[i] && !ended_[i];
    any = any || end_[i];
  }
  if (any) take_inner_ends(end_, false);
}

// Every ended episode (the env's, shaping's) moves its instance on to the
// next episode's limit; an episode still running at its limit is truncated.
void WrappedVectorEnv::end_episodes_by_limit() {
  bool any = false;
  for (size_t i = 0; i < num_envs_; ++i) {
    limit_end_[i] = 0;
    if (terminated_[i] || truncated_[i]) {
      ++episode_index_[i];
      continue;
    }
    const int64_t limit = options_.episode_limit(episode_index_[i]);
    limit_end_[i] = limit > 0 && episode_step_[i] >= limit;
    any = any || limit_end_[i];
  }
  if (!any) return;
  take_inner_ends(limit_end_, true);
  for (size_t i = 0; i < num_envs_; ++i) episode_index_[i] += limit_end_[i];
}

void WrappedVectorEnv::take_inner_ends(std::span<const uint8_t> end, bool truncate) {
  inner_->end_episodes(end, truncate);
  std::copy(inner_->observations_u8().begin(), inner_->observations_u8().end(), obs_u8_.begin());
  const auto final_obs = inner_->final_observations();
  const auto final_u8 = inner_->final_observations_u8();
  for (size_t i = 0; i < num_envs_; ++i) {
    if (!end[i]) continue;
    const size_t row = i * obs_dim_;
    if (!final_obs.empty()) std::copy_n(&final_obs[row], obs_dim_, &final_obs_[row]);
    if (!final_u8.empty()) std::copy_n(&final_u8[row], obs_dim_, &final_obs_u8_[row]);
    (truncate ? truncated_ : terminated_)[i] = 1;
    episode_step_[i] = 0;
  }
  finished_.assign(inner_->finished_episodes().begin(), inner_->finished_episodes().end());
}

void WrappedVectorEnv::step(std::span<const int32_t> actions) {
  if (int_actions_.empty())
    throw InputError(spec_.id + " takes continuous actions, got discrete ones");
  step_impl(actions, int_actions_);
}

void WrappedVectorEnv::step(std::span<const float> actions) {
  if (float_actions_.empty())
    throw InputError(spec_.id + " takes discrete actions, got continuous ones");
  step_impl(actions, float_actions_);
}

std::vector<BufferView> WrappedVectorEnv::state_buffers() {
  std::vector<BufferView> views = inner_->state_buffers();
  if (!int_actions_.empty())
    views.push_back(view_of("held_action", int_actions_, StatePart::Environment));
  if (!float_actions_.empty())
    views.push_back(
        view_of("held_action", float_actions_, StatePart::Environment, {num_envs_, action_dim_}));
  views.push_back(view_of("wrapper_episode_step", episode_step_, StatePart::Environment));
  if (!episode_index_.empty())
    views.push_back(view_of("wrapper_episode_index", episode_index_, StatePart::Environment));
  // The uint8 observations learners read from the wrapper (DQN's replay rows):
  // a copy of the inner env's, restored with it.
  if (!obs_u8_.empty())
    views.push_back(
        view_of("wrapper_observations_u8", obs_u8_, StatePart::Environment, {num_envs_, obs_dim_}));
  views.push_back(view_of("action_noise_counter", noise_counter_, StatePart::Rng));
  return views;
}

}  // namespace lockstep
