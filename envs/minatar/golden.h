#pragma once
// Replaying MinAtar's own transitions (../shared/golden/minatar/README.md):
// every row becomes one instance, set to the row's pre_* state (the sticky
// action memory included), stepped once with its agent action while its
// logged draw stands in for the Philox stream, and compared with the post_*
// state, the applied action, reward, terminal and the observation bits.
// Rows with t == 0 also check the reset: it is fed the logged reset draws and
// must give the row's pre_* state.
#include <charconv>
#include <cstdlib>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/error.h"
#include "engine/table.h"
#include "engine/thread_pool.h"
#include "envs/golden_replay.h"
#include "envs/minatar/board.h"
#include "envs/registry.h"

namespace lockstep::envs::minatar::golden {

inline std::string where(const ColumnTable& table, size_t row, const std::string& column) {
  return table.source + ":" + std::to_string(table.lines[row]) + ": column '" + column + "': ";
}

// A 100-character 0/1 map: character y * 10 + x is cell [y, x].
inline Board parse_map(const ColumnTable& table, size_t row, const std::string& column) {
  const std::string& text = table.text(column)[row];
  if (text.size() != kCells || text.find_first_not_of("01") != std::string::npos)
    throw InputError(where(table, row, column) + "'" + excerpt(text) +
                     "' is not a map of 100 '0'/'1' characters");
  Board b = 0;
  for (int k = 0; k < kCells; ++k)
    if (text[k] == '1') b |= Board{1} << k;
  return b;
}

inline int64_t parse_integer(const ColumnTable& table, size_t row, const std::string& column,
                             int64_t low, int64_t high) {
  const std::string& text = table.text(column)[row];
  int64_t v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || v < low || v > high)
    throw InputError(where(table, row, column) + "'" + excerpt(text) + "' is not an integer in [" +
                     std::to_string(low) + ", " + std::to_string(high) + "]");
  return v;
}

// The logged sticky draw of each row (the C99 hex float, read exactly).
struct RecordedDraws {
  const std::vector<double>* u;
  bool chance(size_t i, double p) const { return (*u)[i] < p; }
};
// The logged reset draws of one row: "randint(2)=k;..." in call order.
struct RecordedResetDraws {
  std::vector<uint32_t> values;
  size_t next = 0;
  uint32_t uniform_int(uint32_t n) {
    if (next >= values.size()) throw InputError("the reset made more draws than were logged");
    const uint32_t v = values[next++];
    if (v >= n) throw InputError("a logged reset draw is outside [0, " + std::to_string(n) + ")");
    return v;
  }
};

inline RecordedResetDraws parse_reset_draws(const ColumnTable& table, size_t row) {
  RecordedResetDraws draws;
  const std::string& text = table.text("reset_draws")[row];
  size_t start = 0;
  while (start < text.size()) {
    size_t stop = text.find(';', start);
    if (stop == std::string::npos) stop = text.size();
    const std::string call = text.substr(start, stop - start);
    const size_t eq = call.find('=');
    uint32_t v = 0;
    if (call.rfind("randint(", 0) != 0 || eq == std::string::npos ||
        std::from_chars(call.data() + eq + 1, call.data() + call.size(), v).ec != std::errc())
      throw InputError(where(table, row, "reset_draws") + "'" + excerpt(call) +
                       "' is not randint(n)=k");
    draws.values.push_back(v);
    start = stop + 1;
  }
  return draws;
}

// Sets (prefix = "pre_") or compares (the report) every state array of the
// kernel from the table's columns, by the kernel's own names.
template <class Kernel>
void set_state(Kernel& kernel, const ColumnTable& table, const std::string& prefix) {
  const size_t rows = table.rows();
  kernel.visit_state([&](const char* name, auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    const std::string column = prefix + name;
    for (size_t r = 0; r < rows; ++r) {
      if constexpr (std::is_same_v<T, uint64_t>) {
        const Board b = parse_map(table, r, column);
        if (values.size() == rows) {  // one word: Breakout's bricks, rows 0..5 only
          if (b >> 64 != 0 || (static_cast<uint64_t>(b) >> 60) != 0)
            throw InputError(where(table, r, column) + "a brick below row 5");
          values[r] = static_cast<uint64_t>(b);
        } else {
          store(b, &values[2 * r]);
        }
      } else {
        const int64_t low = std::is_signed_v<T> ? -1000000 : 0;
        values[r] = static_cast<T>(
            parse_integer(table, r, column, low, std::is_same_v<T, uint8_t> ? 255 : 1000000));
      }
    }
  });
}

template <class Kernel>
void compare_state(Kernel& kernel, const ColumnTable& table, const std::string& prefix,
                   const std::string& label, const std::vector<uint8_t>& rows_to_check,
                   ::lockstep::envs::golden::Comparer& comparer, bool skip_last_action) {
  kernel.visit_state([&](const char* name, auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    if (skip_last_action && std::string(name) == "last_action") return;
    ColumnCheck check{label + name};
    const size_t rows = table.rows();
    for (size_t r = 0; r < rows; ++r) {
      if (!rows_to_check[r]) continue;
      bool same;
      if constexpr (std::is_same_v<T, uint64_t>) {
        const Board want = parse_map(table, r, prefix + name);
        const Board got = values.size() == rows ? Board{values[r]} : load(&values[2 * r]);
        same = want == got;
      } else {
        same = parse_integer(table, r, prefix + name, -1000000, 1000000) ==
               static_cast<int64_t>(values[r]);
      }
      if (!same) {
        ++check.mismatches;
        comparer.row_bad[r] = 1;
      }
    }
    comparer.columns.push_back(check);
  });
}

template <class Kernel>
ReplayReport replay(const EnvSpec& spec, const ColumnTable& table,
                    const VectorEnvOptions& base_options, ThreadPool& pool,
                    const ReplayTolerance&) {
  const size_t rows = table.rows();
  if (rows == 0) throw InputError(table.source + ": no rows");
  VectorEnvOptions options = base_options;
  options.num_envs = rows;
  // The file's settings must be the options' (MinAtar's defaults: 0.1, ramping).
  for (const char* column : {"pre_ramping", "post_ramping"}) {
    if (!table.has(column)) continue;  // Breakout has no ramp
    const std::vector<double> ramping = table.counts(column, true);
    for (size_t r = 0; r < rows; ++r)
      if ((ramping[r] != 0) != options.difficulty_ramping)
        throw InputError(where(table, r, column) + "the file was recorded with ramping " +
                         (ramping[r] != 0 ? "on" : "off") + ", the options have it " +
                         (options.difficulty_ramping ? "on" : "off"));
  }
  Kernel kernel(options);
  kernel.resize(rows);
  set_state(kernel, table, "pre_");
  for (const char* column : {"episode", "env_seed", "policy_seed", "sticky_repeat", "draws",
                             "sticky_u", "truncated", "pre_terminal"})
    table.text(column);  // read for the record; the replay needs only what follows

  std::vector<int32_t> actions(rows);
  std::vector<double> u(rows);
  for (size_t r = 0; r < rows; ++r) {
    actions[r] = static_cast<int32_t>(parse_integer(table, r, "action_agent", 0, 5));
    const std::string& hex = table.text("sticky_u_hex")[r];
    char* end = nullptr;
    u[r] = std::strtod(hex.c_str(), &end);
    if (hex.empty() || end != hex.c_str() + hex.size() || !(u[r] >= 0.0 && u[r] < 1.0))
      throw InputError(where(table, r, "sticky_u_hex") + "'" + excerpt(hex) +
                       "' is not a draw in [0, 1)");
  }
  std::vector<uint8_t> obs(rows * Kernel::kObsDim);
  std::vector<double> reward(rows);
  std::vector<uint8_t> terminal(rows);
  RecordedDraws draws{&u};
  pool.for_each_shard(rows, options.shard_size, [&](size_t, size_t begin, size_t end) {
    kernel.step(begin, end, actions.data(), obs.data(), reward.data(), terminal.data(), draws);
  });

  ::lockstep::envs::golden::Comparer comparer;
  comparer.row_bad.assign(rows, 0);
  const std::vector<uint8_t> every_row(rows, 1);
  compare_state(kernel, table, "post_", "post_", every_row, comparer, false);
  {
    ColumnCheck applied{"action_applied"};
    for (size_t r = 0; r < rows; ++r)
      if (parse_integer(table, r, "action_applied", 0, 5) != kernel.last_action[r]) {
        ++applied.mismatches;
        comparer.row_bad[r] = 1;
      }
    comparer.columns.push_back(applied);
  }
  comparer.compare("reward", table.numbers("reward"), reward.data(), 1, Tolerance{});
  comparer.compare_flags("terminal", table.counts("terminal", true), terminal);
  comparer.compare_flags("post_terminal", table.counts("post_terminal", true), terminal);
  {
    ColumnCheck bits{"obs_after_hex"};
    constexpr size_t kHexChars = (Kernel::kObsDim + 7) / 8 * 2;
    const auto& hex = table.text("obs_after_hex");
    for (size_t r = 0; r < rows; ++r) {
      if (hex[r].size() != kHexChars ||
          hex[r].find_first_not_of("0123456789abcdef") != std::string::npos)
        throw InputError(where(table, r, "obs_after_hex") + "'" + excerpt(hex[r]) + "' is not " +
                         std::to_string(kHexChars) + " lowercase hex digits");
      bool same = true;
      for (size_t k = 0; k < Kernel::kObsDim; ++k) {
        const char digit = hex[r][k / 4];
        const int nibble = digit <= '9' ? digit - '0' : digit - 'a' + 10;
        same &= ((nibble >> (3 - k % 4)) & 1) == obs[r * Kernel::kObsDim + k];
      }
      if (!same) {
        ++bits.mismatches;
        comparer.row_bad[r] = 1;
      }
    }
    comparer.columns.push_back(bits);
  }

  // Resets: the rows that start an episode, fed their logged draws.
  const std::vector<double> t = table.counts("t");
  std::vector<uint8_t> first(rows, 0);
  Kernel fresh(options);
  fresh.resize(rows);
  std::vector<uint8_t> reset_obs(rows * Kernel::kObsDim);
  for (size_t r = 0; r < rows; ++r) {
    if (t[r] != 0) {
      table.text("reset_draws");
      continue;
    }
    first[r] = 1;
    RecordedResetDraws reset_draws = parse_reset_draws(table, r);
    fresh.reset(r, reset_draws, reset_obs.data());
    if (reset_draws.next != reset_draws.values.size())
      throw InputError(where(table, r, "reset_draws") + "the reset used " +
                       std::to_string(reset_draws.next) + " of the " +
                       std::to_string(reset_draws.values.size()) + " logged draws");
  }
  compare_state(fresh, table, "pre_", "reset_", first, comparer, true);
  table.require_all_used();

  ReplayReport report;
  report.env_id = spec.id;
  report.rows = rows;
  for (uint8_t bad : comparer.row_bad) report.mismatched_rows += bad;
  report.columns = std::move(comparer.columns);
  return report;
}

}  // namespace lockstep::envs::minatar::golden
