#include "io/gif.h"

#include <gif_lib.h>

#include <algorithm>
#include <fstream>
#include <memory>

#include "engine/error.h"
#include "io/paths.h"

namespace lockstep::io {
namespace {

int append(GifFileType* gif, const GifByteType* bytes, int count) {
  static_cast<std::string*>(gif->UserData)
      ->append(reinterpret_cast<const char*>(bytes), static_cast<size_t>(count));
  return count;
}

}  // namespace

void write_gif(const std::filesystem::path& path, uint32_t width, uint32_t height,
               const std::vector<GifColor>& palette,
               const std::vector<std::vector<uint8_t>>& frames, int delay_cs) {
  const std::string where = path.string() + ": ";
  if (frames.empty()) throw InputError(where + "no frames to write");
  if (palette.empty() || palette.size() > 256) throw InputError(where + "1 to 256 colours");
  int bits = 1;
  while ((1 << bits) < static_cast<int>(palette.size())) ++bits;
  std::string bytes;
  int error = 0;
  GifFileType* gif = EGifOpen(&bytes, append, &error);
  if (!gif) throw InputError(where + "cannot start a GIF: " + GifErrorString(error));
  std::unique_ptr<GifFileType, void (*)(GifFileType*)> closer(gif, [](GifFileType* g) {
    int e = 0;
    EGifCloseFile(g, &e);
  });
  ColorMapObject* map = GifMakeMapObject(1 << bits, nullptr);
  for (size_t k = 0; k < palette.size(); ++k)
    map->Colors[k] = {palette[k].r, palette[k].g, palette[k].b};
  EGifSetGifVersion(gif, true);
  bool ok = EGifPutScreenDesc(gif, static_cast<int>(width), static_cast<int>(height), bits, 0,
                              map) == GIF_OK;
  GifFreeMapObject(map);
  // Loop forever: the NETSCAPE2.0 application extension.
  const GifByteType loop[3] = {1, 0, 0};
  ok = ok && EGifPutExtensionLeader(gif, APPLICATION_EXT_FUNC_CODE) == GIF_OK &&
       EGifPutExtensionBlock(gif, 11, "NETSCAPE2.0") == GIF_OK &&
       EGifPutExtensionBlock(gif, 3, loop) == GIF_OK && EGifPutExtensionTrailer(gif) == GIF_OK;
  const std::vector<uint8_t>* previous = nullptr;
  std::vector<uint8_t> patch;
  for (const auto& frame : frames) {
    if (!ok) break;
    if (frame.size() != static_cast<size_t>(width) * height)
      throw InputError(where + "a frame of the wrong size");
    // After the first frame, only the rectangle around the pixels that
    // changed (at least one pixel), drawn over the frame before.
    uint32_t left = 0, top = 0, right = width, bottom = height;
    if (previous) {
      left = width;
      top = height;
      right = bottom = 0;
      for (uint32_t y = 0; y < height; ++y)
        for (uint32_t x = 0; x < width; ++x) {
          const size_t k = static_cast<size_t>(y) * width + x;
          if (frame[k] == (*previous)[k]) continue;
          left = std::min(left, x);
          right = std::max(right, x + 1);
          top = std::min(top, y);
          bottom = std::max(bottom, y + 1);
        }
      if (right == 0) left = top = 0, right = bottom = 1;  // no change
    }
    previous = &frame;
    GraphicsControlBlock control{};
    control.DisposalMode = DISPOSE_DO_NOT;
    control.DelayTime = delay_cs;
    control.TransparentColor = NO_TRANSPARENT_COLOR;
    GifByteType extension[4];
    EGifGCBToExtension(&control, extension);
    ok = EGifPutExtension(gif, GRAPHICS_EXT_FUNC_CODE, 4, extension) == GIF_OK &&
         EGifPutImageDesc(gif, static_cast<int>(left), static_cast<int>(top),
                          static_cast<int>(right - left), static_cast<int>(bottom - top), false,
                          nullptr) == GIF_OK;
    for (uint32_t y = top; ok && y < bottom; ++y) {
      patch.assign(&frame[static_cast<size_t>(y) * width + left],
                   &frame[static_cast<size_t>(y) * width + right]);
      ok = EGifPutLine(gif, patch.data(), static_cast<int>(right - left)) == GIF_OK;
    }
  }
  if (!ok) throw InputError(where + "cannot encode the GIF: " + GifErrorString(gif->Error));
  // Closing writes the trailer into `bytes`; only then is the file whole.
  if (EGifCloseFile(closer.release(), &error) != GIF_OK)
    throw InputError(where + "cannot finish the GIF: " + GifErrorString(error));
  write_file_atomic(path, bytes);
}

bool is_gif(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  char signature[6] = {};
  in.read(signature, 6);
  return in.gcount() == 6 && std::string(signature, 3) == "GIF";
}

}  // namespace lockstep::io
