#include "engine/digest.h"

#include <cstdio>

namespace lockstep {

std::string Digest128::hex() const {
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(high),
                static_cast<unsigned long long>(low));
  return buf;
}

Hasher::Hasher() {
  XXH3_128bits_reset(&state_);
}

void Hasher::update(const void* data, size_t bytes) {
  XXH3_128bits_update(&state_, data, bytes);
}

Digest128 Hasher::finish() const {
  const XXH128_hash_t h = XXH3_128bits_digest(&state_);
  return {h.high64, h.low64};
}

}  // namespace lockstep
