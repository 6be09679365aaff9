#pragma once
// Gymnasium's spaces and env specs, as plain data.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace lockstep {

// Bool: one byte, 0 or 1 (stored in HDF5 as h5py's bool enum).
enum class Dtype : uint8_t { Float32, Float64, Int32, Int64, UInt8, UInt32, UInt64, Bool };
const char* dtype_name(Dtype dtype);
size_t dtype_size(Dtype dtype);

struct Space {
  enum class Kind : uint8_t { Discrete, Box };
  Kind kind = Kind::Discrete;
  int64_t n = 0;              // Discrete(n)
  std::vector<size_t> shape;  // Box
  std::vector<double> low;    // Box, one per element
  std::vector<double> high;
  Dtype dtype = Dtype::Int64;  // Gymnasium's Discrete is int64

  static Space discrete(int64_t n);
  static Space box(std::vector<double> low, std::vector<double> high, Dtype dtype);
  bool is_discrete() const { return kind == Kind::Discrete; }
  size_t flat_size() const;      // 1 for Discrete
  double largest_high() const;   // Box: the largest upper bound (0 if none)
  std::string describe() const;  // as Gymnasium prints it
};

// What one unit of a uint8 observation is in its float copy: 1 / high for
// boxes past 1 (pixels: 1/255), 1 for 0/1 grids (MinAtar's cells as they are).
float byte_float_scale(const Space& observations);

struct EnvSpec {
  std::string id;
  Space observation_space;
  Space action_space;
  int max_episode_steps = 0;  // 0: no time limit
  std::optional<double> reward_threshold;
  // > 1: the observation's last axis is this many frames, oldest first (the
  // pixel pipeline), which replay stores once per frame.
  size_t frame_stack = 1;
};

}  // namespace lockstep
