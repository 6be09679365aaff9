#pragma once
// `render`: a person watches a run's trained policy play. The newest
// checkpoint's actor plays `episodes` episodes on one fresh instance
// (evaluation's streams) and every observation, the final ones included,
// becomes a frame of an animated GIF: a grid env's cells (MinAtar) drawn in
// one colour per channel, `scale` pixels a cell; with the pixel pipeline, the
// 84 x 84 grayscale frame the net sees last in its stack, scale / 8 pixels a pixel;
// an env that draws itself as polygons (LunarLander), its scene, scale pixels a metre.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace lockstep::runner {

struct RenderOptions {
  std::filesystem::path run;
  std::filesystem::path out;  // the GIF
  size_t episodes = 1;
  bool deterministic = false;     // the policy's mode instead of samples
  std::string policy = "latest";  // or "heuristic": the env's scripted controller
  bool force = false;             // replace an existing GIF (never another kind of file)
  int scale = 16;                 // pixels a cell
  int delay_cs = 10;              // hundredths of a second a frame
  size_t max_frames = 20000;
  long long seed = -1;  // -1: the run's seed (with evaluation's own stream purposes)
};

struct RenderResult {
  std::string env_id;
  size_t frames = 0;
  std::vector<double> returns;  // one per episode
  bool cut = false;             // max_frames reached before the last episode ended
};

RenderResult render(const RenderOptions& options);

}  // namespace lockstep::runner
