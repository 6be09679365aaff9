#pragma once
// Animated GIFs of indexed frames (giflib): a person watching an agent play.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace lockstep::io {

struct GifColor {
  uint8_t r, g, b;
};

// Frames of width x height palette indices, shown `delay_cs` hundredths of a
// second each, looping forever. At most 256 colours. Encoded in memory, then
// written beside `path` and renamed into place. InputError naming the file.
void write_gif(const std::filesystem::path& path, uint32_t width, uint32_t height,
               const std::vector<GifColor>& palette,
               const std::vector<std::vector<uint8_t>>& frames, int delay_cs);
// True if the file starts with a GIF signature (what write_gif writes).
bool is_gif(const std::filesystem::path& path);

}  // namespace lockstep::io
