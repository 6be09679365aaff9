#include "engine/pixels.h"

#include <algorithm>
#include <cstring>

#include "engine/error.h"

namespace lockstep {

EnvSpec pixel_spec(const EnvSpec& grid, const PixelOptions& o) {
  const Space& obs = grid.observation_space;
  const bool zero_one = !obs.high.empty() && obs.largest_high() <= 1.0;
  // draw() keeps a grid's cell levels on the stack: up to 1024 cells.
  if (obs.dtype != Dtype::UInt8 || obs.shape.size() != 3 || !zero_one ||
      obs.shape[0] * obs.shape[1] > 1024)
    throw InputError(
        "key 'env.pixels': the pixel pipeline draws grid environments (height x "
        "width x channels of 0/1 bytes, up to 1024 cells, as MinAtar's); " +
        grid.id + "'s observation is " + obs.describe());
  if (o.size < 1 || o.size > 1024) throw InputError("key 'env.pixel_size' must be in [1, 1024]");
  if (o.frame_stack < 1 || o.frame_stack > 16)
    throw InputError("key 'env.frame_stack' must be in [1, 16]");
  EnvSpec spec = grid;
  const size_t n = o.size * o.size * o.frame_stack;
  spec.observation_space =
      Space::box(std::vector<double>(n, 0.0), std::vector<double>(n, 255.0), Dtype::UInt8);
  spec.observation_space.shape = {o.size, o.size, o.frame_stack};
  spec.frame_stack = o.frame_stack;
  return spec;
}

PixelFrames::PixelFrames(std::unique_ptr<VectorEnv> inner, const PixelOptions& o)
    : VectorEnv(pixel_spec(inner->spec(), o), inner->num_envs(), inner->max_episode_steps(),
                o.float_observations),
      inner_(std::move(inner)),
      options_(o) {
  const auto& shape = inner_->spec().observation_space.shape;
  const size_t h = shape[0], w = shape[1];
  channels_ = shape[2];
  grid_cells_ = h * w;
  frame_size_ = o.size * o.size;
  source_cell_.resize(frame_size_);
  for (size_t y = 0; y < o.size; ++y)
    for (size_t x = 0; x < o.size; ++x)
      source_cell_[y * o.size + x] = static_cast<uint32_t>((y * h / o.size) * w + x * w / o.size);
  for (size_t c = 0; c < channels_; ++c)
    levels_.push_back(static_cast<uint8_t>((255 * (c + 1) + channels_ / 2) / channels_));
  frame_.resize(frame_size_);
  float_scale_ = byte_float_scale(spec_.observation_space);  // 1/255, as replay decodes
}

void PixelFrames::draw(const uint8_t* grid, uint8_t* frame) const {
  uint8_t cell_level[1024];  // grids of up to 1024 cells
  for (size_t k = 0; k < grid_cells_; ++k) {
    uint8_t level = 0;
    for (size_t c = 0; c < channels_; ++c)
      if (grid[k * channels_ + c]) level = std::max(level, levels_[c]);
    cell_level[k] = level;
  }
  for (size_t p = 0; p < frame_size_; ++p) frame[p] = cell_level[source_cell_[p]];
}

void PixelFrames::push(size_t i, const uint8_t* frame, uint8_t* stacks) {
  const size_t k = options_.frame_stack;
  uint8_t* s = stacks + i * obs_dim_;
  for (size_t p = 0; p < frame_size_; ++p) {
    uint8_t* pixel = s + p * k;
    for (size_t j = 0; j + 1 < k; ++j) pixel[j] = pixel[j + 1];
    pixel[k - 1] = frame[p];
  }
}

void PixelFrames::fill(size_t i, const uint8_t* frame, uint8_t* stacks) {
  const size_t k = options_.frame_stack;
  uint8_t* s = stacks + i * obs_dim_;
  for (size_t p = 0; p < frame_size_; ++p) std::memset(s + p * k, frame[p], k);
}

void PixelFrames::mirror(size_t i, const uint8_t* from, float* to) const {
  if (observations_.empty()) return;
  for (size_t k = i * obs_dim_; k < (i + 1) * obs_dim_; ++k)
    to[k] = static_cast<float>(from[k]) * float_scale_;
}

void PixelFrames::reset(uint64_t seed) {
  inner_->reset(seed);
  const size_t grid = inner_->obs_dim();
  for (size_t i = 0; i < num_envs_; ++i) {
    draw(&inner_->observations_u8()[i * grid], frame_.data());
    fill(i, frame_.data(), obs_u8_.data());
    mirror(i, obs_u8_.data(), observations_.data());
  }
  copy_step_results(*inner_);
}

void PixelFrames::step(std::span<const int32_t> actions) {
  step_impl(actions);
}
void PixelFrames::step(std::span<const float> actions) {
  step_impl(actions);
}

template <class Action>
void PixelFrames::step_impl(std::span<const Action> actions) {
  inner_->step(actions);
  copy_step_results(*inner_);
  const size_t grid = inner_->obs_dim();
  const auto terminated = inner_->terminated(), truncated = inner_->truncated();
  for (size_t i = 0; i < num_envs_; ++i) {
    if (terminated[i] || truncated[i]) {
      // The ended episode's last stack, then the new episode's first.
      std::memcpy(&final_obs_u8_[i * obs_dim_], &obs_u8_[i * obs_dim_], obs_dim_);
      draw(&inner_->final_observations_u8()[i * grid], frame_.data());
      push(i, frame_.data(), final_obs_u8_.data());
      mirror(i, final_obs_u8_.data(), final_obs_.data());
      draw(&inner_->observations_u8()[i * grid], frame_.data());
      fill(i, frame_.data(), obs_u8_.data());
    } else {
      draw(&inner_->observations_u8()[i * grid], frame_.data());
      push(i, frame_.data(), obs_u8_.data());
    }
    mirror(i, obs_u8_.data(), observations_.data());
  }
}

std::vector<BufferView> PixelFrames::state_buffers() {
  std::vector<BufferView> views = inner_->state_buffers();
  views.push_back(view_of("pixel_stacks", obs_u8_, StatePart::Environment, {num_envs_, obs_dim_}));
  if (!observations_.empty())
    views.push_back(view_of("pixel_stacks_float", observations_, StatePart::Environment,
                            {num_envs_, obs_dim_}));
  return views;
}

}  // namespace lockstep
