// `lockstep envs` (every registered environment) and `lockstep envcheck`
// (replays Gymnasium's transitions from a golden CSV and compares).
#include <cstdio>
#include <string>

#include "cli/commands.h"
#include "engine/error.h"
#include "engine/thread_pool.h"
#include "envs/golden_replay.h"
#include "envs/registry.h"
#include "io/csv.h"

namespace lockstep::cli {

Physics parse_physics(const std::string& s) {
  if (s == "exact") return Physics::Exact;
  if (s == "fast") return Physics::Fast;
  throw InputError("--physics must be 'exact' or 'fast', got '" + s + "'");
}

int envs_command() {
  std::printf("%-26s %-58s %-30s %6s %9s %s\n", "id", "observation space", "action space", "limit",
              "threshold", "physics");
  for (const auto& info : envs::registered_envs()) {
    const EnvSpec& s = info.spec;
    std::string threshold =
        s.reward_threshold ? std::to_string(static_cast<int>(*s.reward_threshold)) : "-";
    std::printf("%-26s %-58s %-30s %6d %9s %s\n", s.id.c_str(),
                s.observation_space.describe().c_str(), s.action_space.describe().c_str(),
                s.max_episode_steps, threshold.c_str(),
                info.has_fast_physics ? "exact, fast" : "exact");
  }
  return 0;
}

int envcheck_command(const std::string& env_id, const std::string& path, const std::string& physics,
                     int numpy, int threads) {
  const envs::EnvInfo& info = envs::find_env(env_id);
  VectorEnvOptions options;
  options.physics = parse_physics(physics);
  if (numpy != 1 && numpy != 2) throw InputError("--numpy must be 1 or 2");
  options.numpy = numpy == 1 ? NumpySemantics::V1 : NumpySemantics::V2;
  if (options.physics == Physics::Fast && !info.has_fast_physics)
    throw InputError(env_id + " has no fast physics");
  const ColumnTable table = io::read_csv(path);
  ThreadPool pool(threads);
  const envs::ReplayTolerance tolerance =
      options.physics == Physics::Fast ? envs::fast_physics_tolerance() : envs::ReplayTolerance{};
  const envs::ReplayReport report =
      envs::replay_transitions(env_id, table, options, pool, tolerance);
  std::printf("%s: %zu rows, %zu mismatching rows (physics %s, numpy %d)\n", report.env_id.c_str(),
              report.rows, report.mismatched_rows, physics.c_str(), numpy);
  if (options.physics == Physics::Fast)
    std::printf("  tolerance: state %g ULP or %g, obs %g float32 ULP, reward %g ULP or %g\n",
                tolerance.state.ulp, tolerance.state.abs, tolerance.obs.ulp, tolerance.reward.ulp,
                tolerance.reward.abs);
  std::printf("  %-22s %10s %12s %12s\n", "column", "mismatches", "worst_ulp", "worst_abs");
  for (const auto& c : report.columns)
    std::printf("  %-22s %10zu %12.0f %12.3g\n", c.name.c_str(), c.mismatches, c.worst_ulp,
                c.worst_abs);
  return report.mismatched_rows == 0 ? 0 : 1;
}

}  // namespace lockstep::cli
