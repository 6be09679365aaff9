#include "io/png.h"

#include <png.h>

#include <cstring>

#include "engine/error.h"
#include "io/paths.h"

namespace lockstep::io {

void Image::fill(uint32_t x0, uint32_t y0, uint32_t w, uint32_t h, uint8_t r, uint8_t g,
                 uint8_t b) {
  for (uint32_t y = y0; y < y0 + h && y < height; ++y)
    for (uint32_t x = x0; x < x0 + w && x < width; ++x) {
      uint8_t* p = &rgb[(static_cast<size_t>(y) * width + x) * 3];
      p[0] = r;
      p[1] = g;
      p[2] = b;
    }
}

void write_png(const std::string& path, const Image& image) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = image.width;
  png.height = image.height;
  png.format = PNG_FORMAT_RGB;
  // Encoded in memory, then written beside the path and renamed into place.
  png_alloc_size_t bytes = 0;
  if (!png_image_write_get_memory_size(png, bytes, 0, image.rgb.data(), 0, nullptr))
    throw InputError(path + ": cannot encode PNG (" + png.message + ")");
  std::string encoded(bytes, '\0');
  if (!png_image_write_to_memory(&png, encoded.data(), &bytes, 0, image.rgb.data(), 0, nullptr))
    throw InputError(path + ": cannot encode PNG (" + png.message + ")");
  encoded.resize(bytes);
  write_file_atomic(path, encoded);
}

Image read_png(const std::string& path) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&png, path.c_str()))
    throw InputError(path + ": not a readable PNG (" + png.message + ")");
  png.format = PNG_FORMAT_RGB;
  Image image(png.width, png.height);
  if (!png_image_finish_read(&png, nullptr, image.rgb.data(), 0, nullptr))
    throw InputError(path + ": cannot decode PNG (" + png.message + ")");
  return image;
}

}  // namespace lockstep::io
