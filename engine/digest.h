#pragma once
// XXH3-128 over any sequence of buffers: the fingerprint every determinism
// test and the run digest chain compare.
#define XXH_STATIC_LINKING_ONLY
#include <xxhash.h>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace lockstep {

struct Digest128 {
  uint64_t high = 0;
  uint64_t low = 0;
  std::string hex() const;
  bool operator==(const Digest128&) const = default;
};

class Hasher {
 public:
  Hasher();
  void update(const void* data, size_t bytes);
  template <class T>
  void update(std::span<const T> values) {
    update(values.data(), values.size_bytes());
  }
  template <class T>
  void update(const std::vector<T>& values) {
    update(values.data(), values.size() * sizeof(T));
  }
  Digest128 finish() const;

 private:
  XXH3_state_t state_;
};

}  // namespace lockstep
