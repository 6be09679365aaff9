// The `lockstep` command: parses arguments, wires the libraries, prints.
// Exit status: 0 success, 1 a check failed (envcheck mismatch) or an internal
// error, 2 bad input (one line on stderr naming the file, key, id or index).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

#include "cli/bench_env.h"
#include "engine/build_info.h"
#include "engine/error.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"
#include "io/csv.h"

namespace lockstep::cli {
namespace {

Physics parse_physics(const std::string& s) {
  if (s == "exact") return Physics::Exact;
  if (s == "fast") return Physics::Fast;
  throw InputError("--physics must be 'exact' or 'fast', got '" + s + "'");
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  in >> one >> five >> fifteen;
  return one.empty() ? "unknown" : one + " " + five + " " + fifteen;
}

void print_version() {
  std::printf("lockstep %s (commit %s)\n  isa: %s\n  fp flags: %s\n  compiler: %s\n  build: %s\n",
              build_info::kVersion, build_info::kGitCommit, build_info::kIsa, build_info::kFpFlags,
              build_info::kCompiler, build_info::kBuildType);
}

int cmd_envs() {
  std::printf("%-26s %-58s %-30s %6s %9s %s\n", "id", "observation space", "action space", "limit",
              "threshold", "physics");
  for (const auto& info : envs::registered_envs()) {
    const EnvSpec& s = info.spec;
    std::string threshold = s.reward_threshold ? std::to_string(static_cast<int>(*s.reward_threshold)) : "-";
    std::printf("%-26s %-58s %-30s %6d %9s %s\n", s.id.c_str(), s.observation_space.describe().c_str(),
                s.action_space.describe().c_str(), s.max_episode_steps, threshold.c_str(),
                info.has_fast_physics ? "exact, fast" : "exact");
  }
  return 0;
}

int cmd_envcheck(const std::string& env_id, const std::string& path, const std::string& physics,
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
  const envs::ReplayReport report = envs::replay_transitions(env_id, table, options, pool, tolerance);
  std::printf("%s: %zu rows, %zu mismatching rows (physics %s, numpy %d, tolerance %llu/%llu/%llu ULP state/obs/reward)\n",
              report.env_id.c_str(), report.rows, report.mismatched_rows, physics.c_str(), numpy,
              static_cast<unsigned long long>(tolerance.state_ulp), static_cast<unsigned long long>(tolerance.obs_ulp),
              static_cast<unsigned long long>(tolerance.reward_ulp));
  std::printf("  %-22s %10s %10s\n", "column", "mismatches", "worst_ulp");
  for (const auto& c : report.columns)
    std::printf("  %-22s %10zu %10.0f\n", c.name.c_str(), c.mismatches, c.worst_ulp);
  return report.mismatched_rows == 0 ? 0 : 1;
}

int cmd_bench_env(const BenchEnvConfig& config, bool json) {
  const BenchEnvResult r = run_bench_env(config);
  const char* physics = config.physics == Physics::Fast ? "fast" : "exact";
  if (json) {
    std::printf("{\"env\": \"%s\", \"physics\": \"%s\", \"num_envs\": %zu, \"threads\": %d, \"steps\": %zu, "
                "\"shard_size\": %zu, \"seed\": %llu, \"steps_per_s\": %.1f, \"ns_per_step\": %.3f, "
                "\"episodes\": %llu, \"seconds\": %.4f, \"digest\": \"%s\", \"load_avg\": \"%s\"}\n",
                config.env_id.c_str(), physics, config.num_envs, r.threads, config.steps, config.shard_size,
                static_cast<unsigned long long>(config.seed), r.steps_per_s, r.ns_per_step,
                static_cast<unsigned long long>(r.episodes), r.seconds, r.digest.hex().c_str(),
                load_average().c_str());
  } else {
    std::printf("%s (%s physics): %zu instances x %zu steps on %d threads, shard %zu\n", config.env_id.c_str(),
                physics, config.num_envs, config.steps, r.threads, config.shard_size);
    std::printf("  %.3g steps/s, %.2f ns/step, %llu episodes, %.3f s\n", r.steps_per_s, r.ns_per_step,
                static_cast<unsigned long long>(r.episodes), r.seconds);
    std::printf("  digest %s   (load average %s)\n", r.digest.hex().c_str(), load_average().c_str());
  }
  return 0;
}

int run(int argc, char** argv) {
  CLI::App app{"lockstep: deterministic batched RL simulation and training on CPUs"};
  app.require_subcommand(0, 1);
  bool version = false;
  app.add_flag("--version", version, "print version, ISA and floating-point flags");

  auto* envs_cmd = app.add_subcommand("envs", "list environment ids, spaces and limits");

  std::string check_env, check_file, check_physics = "exact";
  int check_numpy = 2, check_threads = 1;
  auto* envcheck = app.add_subcommand("envcheck", "replay Gymnasium transitions (golden CSV) and compare");
  envcheck->add_option("ENV_ID", check_env, "environment id")->required();
  envcheck->add_option("FILE", check_file, "golden-format CSV")->required();
  envcheck->add_option("--physics", check_physics, "exact or fast");
  envcheck->add_option("--numpy", check_numpy, "NumPy promotion semantics the file was recorded with (1 or 2)");
  envcheck->add_option("--threads", check_threads, "threads (0: all cores)");

  auto* bench = app.add_subcommand("bench", "benchmarks");
  bench->require_subcommand(1);
  BenchEnvConfig bench_config;
  std::string bench_physics = "exact";
  bool bench_json = false;
  auto* bench_env = bench->add_subcommand("env", "step N instances with random actions; report steps/s and a digest");
  bench_env->add_option("ENV_ID", bench_config.env_id, "environment id")->required();
  bench_env->add_option("--num-envs", bench_config.num_envs, "instances")->check(CLI::PositiveNumber);
  bench_env->add_option("--threads", bench_config.threads, "threads (0: all cores)");
  bench_env->add_option("--steps", bench_config.steps, "steps per instance")->check(CLI::PositiveNumber);
  bench_env->add_option("--seed", bench_config.seed, "seed");
  bench_env->add_option("--shard-size", bench_config.shard_size, "instances per shard")->check(CLI::PositiveNumber);
  bench_env->add_option("--physics", bench_physics, "exact or fast");
  bench_env->add_flag("--json", bench_json, "print one JSON object");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "lockstep: %s\n", e.what());
    return 2;
  }

  if (version) {
    print_version();
    return 0;
  }
  if (*envs_cmd) return cmd_envs();
  if (*envcheck) return cmd_envcheck(check_env, check_file, check_physics, check_numpy, check_threads);
  if (*bench_env) {
    bench_config.physics = parse_physics(bench_physics);
    return cmd_bench_env(bench_config, bench_json);
  }
  std::cout << app.help();
  return 0;
}

}  // namespace
}  // namespace lockstep::cli

int main(int argc, char** argv) {
  try {
    return lockstep::cli::run(argc, argv);
  } catch (const lockstep::InputError& e) {
    std::fprintf(stderr, "lockstep: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lockstep: internal error: %s\n", e.what());
    return 1;
  }
}
