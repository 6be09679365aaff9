#pragma once
// RGB pictures written and read with libpng's simplified API.
#include <cstdint>
#include <string>
#include <vector>

namespace lockstep::io {

struct Image {
  uint32_t width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, 3 bytes a pixel
  Image(uint32_t w, uint32_t h) : width(w), height(h), rgb(static_cast<size_t>(w) * h * 3, 255) {}
  void fill(uint32_t x0, uint32_t y0, uint32_t w, uint32_t h, uint8_t r, uint8_t g, uint8_t b);
};

// InputError naming the file when it cannot be written or read.
void write_png(const std::string& path, const Image& image);
Image read_png(const std::string& path);

}  // namespace lockstep::io
