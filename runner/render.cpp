#include "runner/render.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "engine/error.h"
#include "envs/registry.h"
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

// Gymnasium's LunarLander and CarRacing colours, in Scene::Colour's order.
const std::vector<io::GifColor> kScenePalette = {{0, 0, 0},       {255, 255, 255}, {128, 102, 230},
                                                 {77, 77, 128},   {204, 204, 0},   {255, 255, 255},
                                                 {102, 204, 102}, {102, 102, 102}, {255, 255, 255},
                                                 {0, 0, 0},       {204, 0, 0}};

// The scene's polygons filled in order (even-odd rule, at pixel centres)
// into a width x height image; y is up in the scene, down in the image.
void rasterise(const Scene& scene, int width, int height, std::vector<uint8_t>& px) {
  const size_t w = static_cast<size_t>(width);
  px.assign(w * static_cast<size_t>(height), Scene::kSky);
  const float sx = static_cast<float>(width) / scene.width;
  const float sy = static_cast<float>(height) / scene.height;
  std::vector<float> crossings;
  for (const Scene::Polygon& polygon : scene.polygons) {
    const auto& p = polygon.points;
    for (int row = 0; row < height; ++row) {
      const float y = (static_cast<float>(height - row) - 0.5f) / sy;
      crossings.clear();
      for (size_t k = 0; k < p.size(); ++k) {
        const auto& a = p[k];
        const auto& b = p[(k + 1) % p.size()];
        if ((a[1] <= y) != (b[1] <= y))
          crossings.push_back(a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
      }
      std::sort(crossings.begin(), crossings.end());
      for (size_t k = 0; k + 1 < crossings.size(); k += 2) {
        const int first = std::max(0, static_cast<int>(std::ceil(crossings[k] * sx - 0.5f)));
        const int last =
            std::min(width - 1, static_cast<int>(std::floor(crossings[k + 1] * sx - 0.5f)));
        for (int x = first; x <= last; ++x)
          px[static_cast<size_t>(row) * w + static_cast<size_t>(x)] = polygon.colour;
      }
    }
  }
}

// Envs that draw themselves as polygons (Box2D's): one frame a step. The
// step that ends an episode also builds the next one's world, so an episode's
// last frame is its state before that step.
RenderResult render_scene(const RenderOptions& o, algos::Actor& actor) {
  const envs::HeuristicPolicy heuristic =
      o.policy == "heuristic" ? envs::find_heuristic(actor.env_spec().id) : nullptr;
  if (!heuristic)
    load_checkpoint(o.run, find_checkpoint(o.run), actor.checkpoint_buffers(), StateScope::Part);
  actor.reset();
  WrappedVectorEnv& env = actor.env();
  Scene scene;
  env.draw_scene(0, scene);
  // --scale: pixels a metre (16: LunarLander's 20 x 13.3 m as 320 x 213), or
  // a scene's own unit (Racing's 10 m: its whole track).
  const float pixels = static_cast<float>(o.scale) / scene.units_per_scale;
  const int width = static_cast<int>(std::lround(scene.width * pixels));
  const int height = static_cast<int>(std::lround(scene.height * pixels));
  const bool discrete = actor.env_spec().action_space.is_discrete();
  std::vector<int32_t> int_actions(discrete ? 1 : 0);
  std::vector<float> float_actions(discrete ? 0 : env.action_dim());
  RenderResult result;
  result.env_id = actor.env_spec().id;
  std::vector<std::vector<uint8_t>> frames;
  std::vector<uint8_t> px;
  rasterise(scene, width, height, px);
  frames.push_back(px);
  for (uint64_t step = 0; result.returns.size() < o.episodes; ++step) {
    if (frames.size() >= o.max_frames) {
      result.cut = true;
      break;
    }
    if (heuristic)
      envs::act_heuristic(heuristic, env.observations(), 1, env.obs_dim(), env.action_dim(),
                          int_actions, float_actions);
    else
      actor.draw_actions(step, o.deterministic, int_actions, float_actions);
    if (discrete)
      actor.step(std::span<const int32_t>(int_actions));
    else
      actor.step(std::span<const float>(float_actions));
    for (const EpisodeEnd& e : env.finished_episodes()) result.returns.push_back(e.episode_return);
    if (result.returns.size() >= o.episodes) break;
    env.draw_scene(0, scene);
    rasterise(scene, width, height, px);
    frames.push_back(px);
  }
  result.frames = frames.size();
  io::write_gif(o.out, static_cast<uint32_t>(width), static_cast<uint32_t>(height), kScenePalette,
                frames, o.delay_cs);
  return result;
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
  if (o.policy != "latest" && o.policy != "heuristic")
    throw InputError("--policy must be latest or heuristic, got '" + o.policy + "'");
  const StoredRun run = open_run(o.run);
  const uint64_t seed = o.seed >= 0 ? static_cast<uint64_t>(o.seed) : run.algorithm->seed();
  ThreadPool pool(1);
  const std::unique_ptr<algos::Actor> actor =
      run.algorithm->actor(pool, 1, seed, algos::ActorUse::Evaluation);
  const EnvSpec& spec = actor->env_spec();
  Scene scene;
  if (actor->env().draw_scene(0, scene)) return render_scene(o, *actor);
  const auto& shape = spec.observation_space.shape;
  const bool frames_stacked = spec.frame_stack > 1;  // the pixel pipeline: grayscale frames
  if (spec.observation_space.dtype != Dtype::UInt8 || shape.size() != 3 ||
      (!frames_stacked && shape[2] > kMaxChannels))
    throw InputError(
        "render draws grid observations (height x width x up to 8 channels of "
        "uint8, as MinAtar's); " +
        spec.id + "'s are " + spec.observation_space.describe());
  load_checkpoint(o.run, find_checkpoint(o.run), actor->checkpoint_buffers(), StateScope::Part);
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
