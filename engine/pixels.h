#pragma once
// The book's pixel pipeline on any grid environment (MinAtar): each frame is
// drawn as a size x size uint8 grayscale picture (a cell takes the brightest
// level of its set channels, level c = 255 (c + 1) / C; nearest scaling), and
// the observation is the last `frame_stack` frames along the last axis,
// oldest first: Box(0, 255, (size, size, frame_stack), uint8), the layout of
// the book's 84 x 84 x 4 Atari input. After a reset the stack holds the first
// frame repeated (Gymnasium's FrameStackObservation). The float copy learners
// read is value / 255 (the book's input scaling); replay keeps the bytes and
// stores each frame once (engine/replay.h).
#include <cstdint>
#include <memory>
#include <vector>

#include "engine/vector_env.h"

namespace lockstep {

struct PixelOptions {
  size_t size = 84;
  size_t frame_stack = 4;
  bool float_observations = true;
};

// The spec of the pixel observations of a grid env (InputError for any
// other: the pipeline needs height x width x channels of 0/1 bytes).
EnvSpec pixel_spec(const EnvSpec& grid, const PixelOptions& options);

class PixelFrames final : public VectorEnv {
 public:
  PixelFrames(std::unique_ptr<VectorEnv> inner, const PixelOptions& options);

  void reset(uint64_t seed) override;
  void step(std::span<const int32_t> actions) override;
  void step(std::span<const float> actions) override;
  std::vector<BufferView> state_buffers() override;
  std::vector<BufferView> physics_state() override { return inner_->physics_state(); }
  bool keep_final_state() override { return inner_->keep_final_state(); }
  std::vector<BufferView> final_physics_state() override { return inner_->final_physics_state(); }
  bool draw_scene(size_t i, Scene& scene) const override { return inner_->draw_scene(i, scene); }

 private:
  template <class Action>
  void step_impl(std::span<const Action> actions);
  // Draws instance i's grid into `frame` (size x size).
  void draw(const uint8_t* grid, uint8_t* frame) const;
  void push(size_t i, const uint8_t* frame, uint8_t* stacks);  // shift, then newest = frame
  void fill(size_t i, const uint8_t* frame, uint8_t* stacks);  // every frame = frame
  void mirror(size_t i, const uint8_t* from, float* to) const;

  std::unique_ptr<VectorEnv> inner_;
  PixelOptions options_;
  size_t grid_cells_, channels_, frame_size_;
  std::vector<uint32_t> source_cell_;  // output pixel -> grid cell (nearest)
  std::vector<uint8_t> levels_;        // per channel
  std::vector<uint8_t> frame_;         // scratch: one frame
  float float_scale_ = 1.0f;           // the float copy's unit: byte_float_scale
};

}  // namespace lockstep
