#pragma once
// Replaying golden transitions (Gymnasium's, recorded in CSV; the columns of
// tests/data/README.md) through an SoA kernel: every row's recorded state is
// set, its action stepped, and the next state, observation, reward and flags
// compared with the recording, bit for bit or within a stated tolerance.
// Used by the registry (envs/registry.cpp) for `lockstep envcheck`.
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/error.h"
#include "engine/table.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"

namespace lockstep::envs::golden {

inline int64_t ordered_bits(double v) {
  int64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b >= 0 ? b : -(b & std::numeric_limits<int64_t>::max());
}
inline int32_t ordered_bits(float v) {
  int32_t b;
  std::memcpy(&b, &v, sizeof b);
  return b >= 0 ? b : -(b & std::numeric_limits<int32_t>::max());
}
// Units in the last place between a and b, subtracting in integers (a double
// cannot hold the difference of two 64-bit orderings exactly).
template <class T>
double ulp_distance(T a, T b) {
  const int64_t x = ordered_bits(a), y = ordered_bits(b);
  const uint64_t d = x > y ? static_cast<uint64_t>(x) - static_cast<uint64_t>(y)
                           : static_cast<uint64_t>(y) - static_cast<uint64_t>(x);
  return static_cast<double>(d);
}
template <class T>
bool same_bits(T a, T b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

struct Comparer {
  std::vector<ColumnCheck> columns;
  std::vector<uint8_t> row_bad;

  template <class T>
  void compare(const std::string& name, const std::vector<double>& expected, const T* actual,
               size_t stride, const Tolerance& tolerance) {
    ColumnCheck check{name};
    for (size_t r = 0; r < expected.size(); ++r) {
      const T want = static_cast<T>(expected[r]);
      const T got = actual[r * stride];
      const double ulp = ulp_distance(want, got);
      const double abs = std::fabs(static_cast<double>(want) - static_cast<double>(got));
      check.worst_ulp = std::max(check.worst_ulp, ulp);
      check.worst_abs = std::max(check.worst_abs, abs);
      const bool within = ulp <= tolerance.ulp || abs <= tolerance.abs;
      if (!same_bits(want, got) && !within) {
        ++check.mismatches;
        row_bad[r] = 1;
      }
    }
    columns.push_back(check);
  }
  template <class Values>
  void compare_integers(const std::string& name, const std::vector<double>& expected,
                        const Values& actual) {
    ColumnCheck check{name};
    for (size_t r = 0; r < expected.size(); ++r) {
      const double diff = std::fabs(expected[r] - actual[r]);
      check.worst_abs = std::max(check.worst_abs, diff);
      if (diff != 0) {
        ++check.mismatches;
        row_bad[r] = 1;
      }
    }
    columns.push_back(check);
  }
  void compare_flags(const std::string& name, const std::vector<double>& expected,
                     const std::vector<uint8_t>& actual) {
    ColumnCheck check{name};
    for (size_t r = 0; r < expected.size(); ++r) {
      if ((expected[r] != 0) != (actual[r] != 0)) {
        ++check.mismatches;
        row_bad[r] = 1;
      }
    }
    columns.push_back(check);
  }
};

// The columns every golden file has beside the state: episode and t (whole
// numbers), state_dtype (what Gymnasium held: float32, float64, tuple or int;
// shared/golden/README.md), terminated and truncated (0 or 1).
inline void check_golden_columns(const ColumnTable& table) {
  table.counts("episode");
  table.counts("t");
  table.counts("terminated", true);
  table.counts("truncated", true);
  const auto& dtype = table.text("state_dtype");
  for (size_t r = 0; r < dtype.size(); ++r)
    if (dtype[r] != "float32" && dtype[r] != "float64" && dtype[r] != "tuple" && dtype[r] != "int")
      throw InputError(table.source + ":" + std::to_string(table.lines[r]) +
                       ": column 'state_dtype': '" + excerpt(dtype[r]) +
                       "' is not float32, float64, tuple or int");
}

// A recorded state must be a state: NaN and inf are bad input, not a mismatch.
inline std::vector<double> finite_column(const ColumnTable& table, const std::string& name) {
  std::vector<double> column = table.numbers(name);
  for (size_t r = 0; r < column.size(); ++r)
    if (!std::isfinite(column[r]))
      throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": column '" + name +
                       "': " + excerpt(table.text(name)[r]) + " is not a finite state");
  return column;
}

template <class Kernel>
ReplayReport replay(const EnvSpec& spec, const ColumnTable& table,
                    const VectorEnvOptions& base_options, ThreadPool& pool,
                    const ReplayTolerance& tolerance) {
  using Action = typename Kernel::Action;
  const size_t rows = table.rows();
  if (rows == 0) throw InputError(table.source + ": no rows");
  check_golden_columns(table);
  VectorEnvOptions options = base_options;
  options.num_envs = rows;
  Kernel kernel(options);
  kernel.resize(rows);

  // The recorded state before the step.
  kernel.visit_state([&](const char* name, auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    if constexpr (std::is_same_v<T, double>) {
      const std::vector<double> column = finite_column(table, name);
      values.assign(column.begin(), column.end());
    } else if constexpr (std::is_same_v<T, int32_t>) {  // integer states (grid worlds)
      const std::vector<double> column = finite_column(table, name);
      for (size_t r = 0; r < rows; ++r) {
        if (column[r] != std::floor(column[r]) || std::fabs(column[r]) > 1e9)
          throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": column '" +
                           name + "': " + excerpt(table.text(name)[r]) +
                           " is not an integer state");
        values[r] = static_cast<int32_t>(column[r]);
      }
    } else if constexpr (std::is_same_v<T, uint8_t>) {  // state_is_float32
      const auto& dtype = table.text("state_dtype");
      for (size_t r = 0; r < rows; ++r) values[r] = dtype[r] == "float32";
    }
  });

  // The recorded actions, checked like VectorEnv::step checks them.
  constexpr bool kDiscrete = std::is_same_v<Action, int32_t>;
  const std::vector<double> recorded = table.numbers(Kernel::kActionColumn);
  std::vector<Action> actions(rows);
  for (size_t r = 0; r < rows; ++r) {
    if constexpr (kDiscrete) {
      if (!(recorded[r] >= 0 && recorded[r] < Kernel::kNumActions) ||
          recorded[r] != std::floor(recorded[r]))
        throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": action " +
                         excerpt(table.text(Kernel::kActionColumn)[r]) + " is outside Discrete(" +
                         std::to_string(Kernel::kNumActions) + ")");
      actions[r] = static_cast<int32_t>(recorded[r]);
    } else {
      actions[r] = static_cast<float>(recorded[r]);  // the float32 value Gymnasium was given
      if (std::isnan(actions[r]))
        throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": action is NaN");
    }
  }

  std::vector<float> obs(rows * Kernel::kObsDim);
  std::vector<double> reward(rows);
  std::vector<uint8_t> terminated(rows);
  pool.for_each_shard(rows, options.shard_size, [&](size_t, size_t begin, size_t end) {
    kernel.step(begin, end, actions.data(), obs.data(), reward.data(), terminated.data());
  });

  Comparer comparer;
  comparer.row_bad.assign(rows, 0);
  kernel.visit_state([&](const char* name, auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    if constexpr (std::is_same_v<T, double>)
      comparer.compare(std::string("next_") + name, table.numbers(std::string("next_") + name),
                       values.data(), 1, tolerance.state);
    else if constexpr (std::is_same_v<T, int32_t>)
      comparer.compare_integers(std::string("next_") + name,
                                table.numbers(std::string("next_") + name), values);
  });
  for (size_t k = 0; k < Kernel::kObsDim; ++k)
    comparer.compare(std::string("obs_") + Kernel::kObsNames[k],
                     table.numbers(std::string("obs_") + Kernel::kObsNames[k]), obs.data() + k,
                     Kernel::kObsDim, tolerance.obs);
  comparer.compare("reward", table.numbers("reward"), reward.data(), 1, tolerance.reward);
  comparer.compare_flags("terminated", table.numbers("terminated"), terminated);
  // truncated is the time limit, not physics: t + 1 >= max_episode_steps.
  const std::vector<double> t = table.numbers("t");
  std::vector<uint8_t> truncated(rows);
  for (size_t r = 0; r < rows; ++r)
    truncated[r] = spec.max_episode_steps > 0 && t[r] + 1 >= spec.max_episode_steps;
  comparer.compare_flags("truncated", table.numbers("truncated"), truncated);

  table.require_all_used();
  ReplayReport report{spec.id, rows, 0, std::move(comparer.columns)};
  for (uint8_t bad : comparer.row_bad) report.mismatched_rows += bad;
  return report;
}

}  // namespace lockstep::envs::golden
