// `lockstep eval RUN_DIR`: the trained policy's returns on fresh episodes.
#include <cstdio>

#include "cli/commands.h"
#include "io/json.h"
#include "runner/evaluate.h"

namespace lockstep::cli {

int eval_command(const EvalOptions& options) {
  runner::EvalOptions o;
  o.run = options.run_dir;
  o.episodes = options.episodes;
  o.deterministic = options.deterministic;
  o.threads = options.threads;
  o.seed = options.seed;
  o.policy = options.policy;
  const runner::EvalResult r = runner::evaluate(o);
  if (options.json) {
    std::printf(
        "{\"env_id\": %s, \"episodes\": %zu, \"deterministic\": %s, \"seed\": %llu, "
        "\"mean_return\": %s, \"std_return\": %s, \"min_return\": %s, \"max_return\": %s, "
        "\"mean_length\": %s, \"terminated_share\": %s",
        io::json_string(r.env_id).c_str(), r.episodes, o.deterministic ? "true" : "false",
        static_cast<unsigned long long>(r.seed), io::json_number(r.mean_return).c_str(),
        io::json_number(r.std_return).c_str(), io::json_number(r.min_return).c_str(),
        io::json_number(r.max_return).c_str(), io::json_number(r.mean_length).c_str(),
        io::json_number(static_cast<double>(r.terminated) / static_cast<double>(r.episodes))
            .c_str());
    // The env's progress measures at the episodes' ends (Racing: laps, distance_raced).
    for (const auto& p : r.progress)
      std::printf(", \"%s\": {\"mean\": %s, \"min\": %s, \"max\": %s}", p.name.c_str(),
                  io::json_number(p.mean).c_str(), io::json_number(p.min).c_str(),
                  io::json_number(p.max).c_str());
    std::printf("}\n");
    return 0;
  }
  std::printf(
      "%s, %zu episodes (%s policy, seed %llu): return %.2f +- %.2f (min %.2f, max %.2f), mean "
      "length %.1f, %zu terminated before the time limit\n",
      r.env_id.c_str(), r.episodes,
      o.policy == "heuristic" ? "heuristic"
      : o.deterministic       ? "deterministic"
                              : "stochastic",
      static_cast<unsigned long long>(r.seed), r.mean_return, r.std_return, r.min_return,
      r.max_return, r.mean_length, r.terminated);
  for (const auto& p : r.progress)
    std::printf("  %s at the episodes' end: %.2f (min %.2f, max %.2f)\n", p.name.c_str(), p.mean,
                p.min, p.max);
  return 0;
}

}  // namespace lockstep::cli
