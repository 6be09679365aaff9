// `lockstep export RUN_DIR --format minari|d4rl`.
#include <cstdio>

#include "cli/commands.h"
#include "io/json.h"
#include "runner/export.h"

namespace lockstep::cli {

int export_command(const ExportOptions& options) {
  const runner::ExportResult r = runner::export_dataset(options);
  const double transitions = static_cast<double>(r.transitions);
  double total_return = 0;
  for (double x : r.returns) total_return += x;
  const double mean_return = total_return / static_cast<double>(r.returns.size());
  if (options.json) {
    std::printf(
        "{\"format\": \"%s\", \"path\": %s, \"episodes\": %zu, \"transitions\": %llu, "
        "\"collect_seconds\": %.4f, \"write_seconds\": %.4f, \"transitions_per_s\": %.1f, "
        "\"write_transitions_per_s\": %.1f, \"mean_return\": %.6g, \"returns\": [",
        r.format.c_str(), io::json_string(r.path).c_str(), r.returns.size(),
        static_cast<unsigned long long>(r.transitions), r.collect_seconds, r.write_seconds,
        transitions / (r.collect_seconds + r.write_seconds), transitions / r.write_seconds,
        mean_return);
    for (size_t k = 0; k < r.returns.size(); ++k)
      std::printf("%s%s", k ? ", " : "", io::json_number(r.returns[k]).c_str());
    std::printf("]}\n");
    return 0;
  }
  std::printf("exported %zu episodes, %llu transitions of %s (%s) to %s\n", r.returns.size(),
              static_cast<unsigned long long>(r.transitions), r.env_id.c_str(), r.algorithm.c_str(),
              r.path.c_str());
  std::printf(
      "  collect %.3f s, write %.3f s: %.3g transitions/s (%.3g written/s); mean return %.2f\n",
      r.collect_seconds, r.write_seconds, transitions / (r.collect_seconds + r.write_seconds),
      transitions / r.write_seconds, mean_return);
  return 0;
}

}  // namespace lockstep::cli
