#include "runner/render.h"

#include <algorithm>
#include <memory>

#include "engine/error.h"
#include "io/gif.h"
#include "runner/run_files.h"
#include "runner/session.h"

namespace lockstep::runner {
namespace {

// Background, then one colour per channel (a cell shows its highest set
// channel), then the grid lines.
const std::vector<io::GifColor> kPalette = {
    {16, 16, 24},    {230, 230, 230}, {236, 84, 76},  {250, 190, 60}, {80, 160, 230},
    {110, 200, 110}, {200, 120, 220}, {240, 140, 60}, {60, 200, 200}, {44, 44, 56}};
constexpr size_t kMaxChannels = 8;
constexpr uint8_t kGridLine = 9;

// One frame: cell (y, x) of an H x W x C grid of 0/1 bytes.
void draw(const uint8_t* grid, size_t h, size_t w, size_t c, int scale, std::vector<uint8_t>& px) {
  const size_t width = w * static_cast<size_t>(scale);
  px.assign(width * h * static_cast<size_t>(scale), kGridLine);
  for (size_t y = 0; y < h; ++y)
    for (size_t x = 0; x < w; ++x) {
      uint8_t colour = 0;
      for (size_t k = 0; k < c; ++k)
        if (grid[(y * w + x) * c + k]) colour = static_cast<uint8_t>(k + 1);
      // One pixel of grid line on the cell's top and left.
      for (int dy = 1; dy < scale; ++dy)
        for (int dx = 1; dx < scale; ++dx)
          px[(y * static_cast<size_t>(scale) + static_cast<size_t>(dy)) * width +
             x * static_cast<size_t>(scale) + static_cast<size_t>(dx)] = colour;
    }
}

}  // namespace

RenderResult render(const RenderOptions& o) {
  if (o.episodes < 1) throw InputError("--episodes must be at least 1");
  if (o.scale < 2 || o.scale > 64) throw InputError("--scale must be in [2, 64]");
  if (std::filesystem::exists(o.out)) {
    if (!o.force) throw InputError(o.out.string() + " exists; give --force to replace it");
    if (!io::is_gif(o.out))
      throw InputError(o.out.string() + " exists and is not a GIF: not replaced");
  }
  const StoredRun run = open_run(o.run);
  const uint64_t seed = o.seed >= 0 ? static_cast<uint64_t>(o.seed) : run.algorithm->seed();
  ThreadPool pool(1);
  const std::unique_ptr<algos::Actor> actor =
      run.algorithm->actor(pool, 1, seed, algos::ActorUse::Evaluation);
  const EnvSpec& spec = actor->env_spec();
  const auto& shape = spec.observation_space.shape;
  const bool frames_stacked = spec.frame_stack > 1;  // the pixel pipeline: grayscale frames
  if (spec.observation_space.dtype != Dtype::UInt8 || shape.size() != 3 ||
      (!frames_stacked && shape[2] > kMaxChannels))
    throw InputError(
        "render draws grid observations (height x width x up to 8 channels of "
        "uint8, as MinAtar's); " +
        spec.id + "'s are " + spec.observation_space.describe());
  load_checkpoint(o.run, find_checkpoint(o.run), actor->checkpoint_buffers());
  actor->reset();
  WrappedVectorEnv& env = actor->env();
  const size_t h = shape[0], w = shape[1], c = shape[2];
  // Pixel frames: the newest frame of each stack in 256 grays, a pixel of it
  // scale / 8 pixels wide (16: 2, so 84 x 84 becomes 168 x 168).
  const int scale = frames_stacked ? std::max(1, o.scale / 8) : o.scale;
  std::vector<io::GifColor> grays;
  for (int v = 0; v < 256; ++v)
    grays.push_back({static_cast<uint8_t>(v), static_cast<uint8_t>(v), static_cast<uint8_t>(v)});
  const auto picture = [&](const uint8_t* obs, std::vector<uint8_t>& out) {
    if (!frames_stacked) return draw(obs, h, w, c, scale, out);
    const size_t width = w * static_cast<size_t>(scale);
    out.resize(width * h * static_cast<size_t>(scale));
    for (size_t y = 0; y < out.size() / width; ++y)
      for (size_t x = 0; x < width; ++x)
        out[y * width + x] = obs[((y / scale) * w + x / scale) * c + (c - 1)];
  };
  const bool discrete = spec.action_space.is_discrete();
  std::vector<int32_t> int_actions(discrete ? 1 : 0);
  std::vector<float> float_actions(discrete ? 0 : env.action_dim());
  RenderResult result;
  result.env_id = spec.id;
  std::vector<std::vector<uint8_t>> frames;
  std::vector<uint8_t> px;
  picture(env.observations_u8().data(), px);
  frames.push_back(px);
  for (uint64_t step = 0; result.returns.size() < o.episodes; ++step) {
    if (frames.size() >= o.max_frames) {
      result.cut = true;
      break;
    }
    actor->draw_actions(step, o.deterministic, int_actions, float_actions);
    if (discrete)
      actor->step(std::span<const int32_t>(int_actions));
    else
      actor->step(std::span<const float>(float_actions));
    const bool ended = !env.finished_episodes().empty();
    // An ended episode shows its final observation, then the next one's first.
    picture((ended ? env.final_observations_u8() : env.observations_u8()).data(), px);
    frames.push_back(px);
    if (ended) {
      result.returns.push_back(env.finished_episodes()[0].episode_return);
      if (result.returns.size() < o.episodes) {
        picture(env.observations_u8().data(), px);
        frames.push_back(px);
      }
    }
  }
  result.frames = frames.size();
  io::write_gif(o.out, static_cast<uint32_t>(w) * static_cast<uint32_t>(scale),
                static_cast<uint32_t>(h) * static_cast<uint32_t>(scale),
                frames_stacked ? grays : kPalette, frames, o.delay_cs);
  return result;
}

}  // namespace lockstep::runner
