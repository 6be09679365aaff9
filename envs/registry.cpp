#include "envs/registry.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <type_traits>

#include "engine/error.h"
#include "engine/soa_env.h"
#include "envs/acrobot.h"
#include "envs/cartpole.h"
#include "envs/grid_worlds.h"
#include "envs/mountain_car.h"
#include "envs/mountain_car_continuous.h"
#include "envs/pendulum.h"

namespace lockstep::envs {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = std::numbers::pi;

using Factory = std::unique_ptr<VectorEnv> (*)(const EnvSpec&, const VectorEnvOptions&,
                                               ThreadPool&);
using Replayer = ReplayReport (*)(const EnvSpec&, const ColumnTable&, const VectorEnvOptions&,
                                  ThreadPool&, const ReplayTolerance&);

struct Entry {
  EnvInfo info;
  Factory make;
  Replayer replay;
};

template <class Kernel>
std::unique_ptr<VectorEnv> make_env(const EnvSpec& spec, const VectorEnvOptions& options,
                                    ThreadPool& pool) {
  return std::make_unique<SoaVectorEnv<Kernel>>(spec, options, pool);
}

// --- replay of golden transitions -------------------------------------------

int64_t ordered_bits(double v) {
  int64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b >= 0 ? b : -(b & std::numeric_limits<int64_t>::max());
}
int32_t ordered_bits(float v) {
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
void check_golden_columns(const ColumnTable& table) {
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
std::vector<double> finite_column(const ColumnTable& table, const std::string& name) {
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

// --- the registry ------------------------------------------------------------

template <class Kernel>
Entry entry(EnvSpec spec, bool fast) {
  return {{std::move(spec), fast}, &make_env<Kernel>, &replay<Kernel>};
}

EnvSpec spec(std::string id, Space obs, Space action, int limit, std::optional<double> threshold) {
  return {std::move(id), std::move(obs), std::move(action), limit, threshold};
}

const std::vector<Entry>& entries() {
  static const std::vector<Entry> table = [] {
    const Space cartpole_obs =
        Space::box({-4.8, -kInf, -CartPole::theta_threshold_radians * 2, -kInf},
                   {4.8, kInf, CartPole::theta_threshold_radians * 2, kInf}, Dtype::Float32);
    const Space mountain_obs = Space::box({-1.2, -0.07}, {0.6, 0.07}, Dtype::Float32);
    const Space pendulum_obs = Space::box({-1.0, -1.0, -8.0}, {1.0, 1.0, 8.0}, Dtype::Float32);
    const Space acrobot_obs = Space::box({-1.0, -1.0, -1.0, -1.0, -4 * kPi, -9 * kPi},
                                         {1.0, 1.0, 1.0, 1.0, 4 * kPi, 9 * kPi}, Dtype::Float32);
    const Space torque = Space::box({-2.0}, {2.0}, Dtype::Float32);
    std::vector<Entry> e;
    e.push_back(
        entry<CartPole>(spec("CartPole-v1", cartpole_obs, Space::discrete(2), 500, 475.0), true));
    e.push_back(
        entry<CartPole>(spec("CartPole-v0", cartpole_obs, Space::discrete(2), 200, 195.0), true));
    e.push_back(entry<MountainCar>(
        spec("MountainCar-v0", mountain_obs, Space::discrete(3), 200, -110.0), false));
    e.push_back(
        entry<MountainCarContinuous>(spec("MountainCarContinuous-v0", mountain_obs,
                                          Space::box({-1.0}, {1.0}, Dtype::Float32), 999, 90.0),
                                     false));
    e.push_back(
        entry<Pendulum>(spec("Pendulum-v1", pendulum_obs, torque, 200, std::nullopt), true));
    e.push_back(
        entry<Pendulum>(spec("Pendulum-v0", pendulum_obs, torque, 200, std::nullopt), true));
    e.push_back(
        entry<Acrobot>(spec("Acrobot-v1", acrobot_obs, Space::discrete(3), 500, -100.0), true));
    // Grid worlds: 48 cells, 4 moves, no time limit.
    const Space cells = Space::discrete(48), moves = Space::discrete(4);
    e.push_back(entry<CliffWalking>(spec("CliffWalking-v1", cells, moves, 0, std::nullopt), false));
    e.push_back(
        entry<BookCliffWalking>(spec("book/CliffWalking", cells, moves, 0, std::nullopt), false));
    e.push_back(entry<BookGridWorld>(spec("book/GridWorld", cells, moves, 0, std::nullopt), false));
    return e;
  }();
  return table;
}

const Entry& find_entry(std::string_view id) {
  for (const Entry& e : entries())
    if (e.info.spec.id == id) return e;
  std::string known;
  for (const Entry& e : entries()) known += (known.empty() ? "" : ", ") + e.info.spec.id;
  throw InputError("unknown env id '" + std::string(id) + "' (known: " + known + ")");
}

}  // namespace

const std::vector<EnvInfo>& registered_envs() {
  static const std::vector<EnvInfo> infos = [] {
    std::vector<EnvInfo> v;
    for (const Entry& e : entries()) v.push_back(e.info);
    return v;
  }();
  return infos;
}

const EnvInfo& find_env(std::string_view id) {
  return find_entry(id).info;
}

std::unique_ptr<VectorEnv> make_vector_env(std::string_view id, const VectorEnvOptions& options,
                                           ThreadPool& pool) {
  const Entry& e = find_entry(id);
  return e.make(e.info.spec, options, pool);
}

// Measured with `lockstep envcheck ... --physics fast` on the golden files:
// worst 16 ULP (Pendulum theta_dot) and 7.1e-15 absolute (Acrobot); Highway's
// sin/cos are within 3 ULP and the rest of the arithmetic is unchanged.
ReplayTolerance fast_physics_tolerance() {
  return {{16, 1e-14}, {1, 0}, {16, 1e-14}};
}

ReplayReport replay_transitions(std::string_view id, const ColumnTable& table,
                                const VectorEnvOptions& options, ThreadPool& pool,
                                const ReplayTolerance& tolerance) {
  const Entry& e = find_entry(id);
  return e.replay(e.info.spec, table, options, pool, tolerance);
}

}  // namespace lockstep::envs
