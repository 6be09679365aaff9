#pragma once
// Environments by Gymnasium id.
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "engine/spaces.h"
#include "engine/table.h"
#include "engine/thread_pool.h"
#include "engine/vector_env.h"

namespace lockstep::envs {

struct EnvInfo {
  EnvSpec spec;
  bool has_fast_physics;
  // A Box2D world per instance (envs/box2d/): ~20x a classic-control step's
  // cost, and each episode builds a new world, whose Box2D allocations are
  // bounded per episode rather than zero.
  bool box2d_worlds = false;
  // State components that measure how far an episode got (Racing's laps and
  // distance): `eval` reports them at each episode's end.
  std::vector<std::string> progress = {};
};

const std::vector<EnvInfo>& registered_envs();

// A scripted controller an env ships with (Gymnasium's LunarLander
// heuristic): one instance's raw observation in, its action out (in
// `discrete` or the action-dim floats of `continuous`).
using HeuristicPolicy = void (*)(const float* observation, int32_t* discrete, float* continuous);
// The env's heuristic; InputError naming the id when it has none.
HeuristicPolicy find_heuristic(std::string_view id);
// The heuristic's actions for n instances' observations (n x obs_dim) into
// `discrete` (n) or `continuous` (n x action_dim), whichever the env takes.
void act_heuristic(HeuristicPolicy heuristic, std::span<const float> observations, size_t n,
                   size_t obs_dim, size_t action_dim, std::span<int32_t> discrete,
                   std::span<float> continuous);
// InputError naming the id (and the known ids) when it is not registered.
const EnvInfo& find_env(std::string_view id);
std::unique_ptr<VectorEnv> make_vector_env(std::string_view id, const VectorEnvOptions& options,
                                           ThreadPool& pool);

// Replaying golden transitions (the columns of tests/data/README.md): every row
// becomes one instance, set to the row's recorded state and stepped once with
// its action; the results are compared with the recorded ones.
// A value passes if its bits equal the recorded ones, or it is within `ulp`
// units in the last place, or within `abs` of it (ULPs mean nothing for
// results near zero after cancellation). Exact physics uses all zeros.
struct Tolerance {
  double ulp = 0;
  double abs = 0;
};
struct ReplayTolerance {
  Tolerance state;   // float64
  Tolerance obs;     // float32 ULPs
  Tolerance reward;  // float64
};
// The stated tolerance of the fast physics against Gymnasium.
ReplayTolerance fast_physics_tolerance();

struct ColumnCheck {
  std::string name;
  size_t mismatches = 0;
  double worst_ulp = 0;  // over all rows, mismatching or within tolerance
  double worst_abs = 0;
};
struct ReplayReport {
  std::string env_id;
  size_t rows = 0;
  size_t mismatched_rows = 0;
  std::vector<ColumnCheck> columns;
};
ReplayReport replay_transitions(std::string_view id, const ColumnTable& table,
                                const VectorEnvOptions& options, ThreadPool& pool,
                                const ReplayTolerance& tolerance);

}  // namespace lockstep::envs
