// Tests' stand-in for a checkpoint restore: one env's or run's state buffers
// copied into another's, after checking the two list the same buffers; and
// a float buffer of a state read by name.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "engine/spaces.h"
#include "engine/state.h"

namespace lockstep::test_support {

// Call through ASSERT_NO_FATAL_FAILURE: a mismatch stops the copy.
inline void copy_state(const std::vector<BufferView>& from, const std::vector<BufferView>& to) {
  ASSERT_EQ(from.size(), to.size());
  for (size_t k = 0; k < from.size(); ++k) {
    ASSERT_EQ(from[k].name, to[k].name);
    ASSERT_EQ(from[k].count, to[k].count) << from[k].name;
    ASSERT_EQ(from[k].dtype, to[k].dtype) << from[k].name;
    std::memcpy(to[k].data, from[k].data, from[k].count * dtype_size(from[k].dtype));
  }
}

// The values of the float buffer `name` (a failure, and none, without one).
inline std::vector<float> float_buffer(const std::vector<BufferView>& state,
                                       const std::string& name) {
  for (const BufferView& v : state)
    if (v.name == name) {
      const auto* values = static_cast<const float*>(v.data);
      return {values, values + v.count};
    }
  ADD_FAILURE() << "no state buffer '" << name << "'";
  return {};
}

}  // namespace lockstep::test_support
