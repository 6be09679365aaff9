#include "cli/train_cmd.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>

#include "algos/a2c.h"
#include "algos/ppo.h"
#include "engine/build_info.h"
#include "engine/error.h"
#include "envs/registry.h"
#include "io/config.h"
#include "io/hdf5.h"

namespace lockstep::cli {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

// --- Reading configs -------------------------------------------------------------------------

void read_env(io::Config& config, algos::EnvConfig& c) {
  config.get("env_id", c.env_id);
  config.get("num_envs", c.num_envs);
  config.get("shard_size", c.shard_size);
  config.get("env.physics", c.physics);
  config.get("env.max_episode_steps", c.max_episode_steps);
  config.get("env.normalize_obs", c.normalize_obs);
  config.get("env.normalize_reward", c.normalize_reward);
  config.get("env.obs_clip", c.obs_clip);
  config.get("env.reward_clip", c.reward_clip);
  config.get("env.bootstrap_truncated", c.bootstrap_truncated);
  config.get("wrappers.action_every", c.action_every);
  config.get("wrappers.action_noise", c.action_noise);
  config.get("wrappers.clip_actions", c.clip_actions);
  config.get("wrappers.reward_scale", c.reward_scale);
  config.get("wrappers.reward_shaping", c.reward_shaping);
}

void read_net(io::Config& config, algos::NetConfig& c) {
  config.get("net.trunk", c.trunk);
  config.get("net.actor_hidden", c.actor_hidden);
  config.get("net.critic_hidden", c.critic_hidden);
  config.get("net.activation", c.activation);
  config.get("net.init", c.init);
  config.get("net.bias", c.bias);
  config.get("net.actor_out_gain", c.actor_out_gain);
  config.get("net.critic_out_gain", c.critic_out_gain);
  config.get("net.critic_out_uniform", c.critic_out_uniform);
  config.get("net.head", c.head);
  config.get("net.init_log_std", c.init_log_std);
  config.get("net.sigma_offset", c.sigma_offset);
}

void read_optimizer(io::Config& config, const std::string& t, algos::OptimizerConfig& c) {
  config.get(t + ".optimizer", c.kind);
  config.get(t + ".lr", c.lr);
  config.get(t + ".final_lr", c.final_lr);
  config.get(t + ".anneal_lr", c.anneal_lr);
  config.get(t + ".adam_eps", c.adam_eps);
  config.get(t + ".beta1", c.beta1);
  config.get(t + ".beta2", c.beta2);
  config.get(t + ".rmsprop_alpha", c.rmsprop_alpha);
  config.get(t + ".rmsprop_eps", c.rmsprop_eps);
  config.get(t + ".weight_decay", c.weight_decay);
  config.get(t + ".max_grad_norm", c.max_grad_norm);
}

// Validation errors name the config file.
template <class Fn>
void in_file(const io::Config& config, Fn&& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    throw InputError(config.source() + ": " + e.what());
  }
}

// The keys PPO and A2C share; `t` is the algorithm's table.
void read_on_policy(io::Config& config, const std::string& t, algos::OnPolicyConfig& c) {
  read_env(config, c.env);
  read_net(config, c.net);
  config.get("total_steps", c.total_steps);
  config.get("seed", c.seed);
  read_optimizer(config, t, c.optim);
  config.get(t + ".rollout_steps", c.rollout_steps);
  config.get(t + ".gamma", c.gamma);
  config.get(t + ".gae_lambda", c.gae_lambda);
  config.get(t + ".vf_coef", c.vf_coef);
  config.get(t + ".ent_coef", c.ent_coef);
  config.get(t + ".norm_adv", c.norm_adv);
}

algos::PpoConfig read_ppo(io::Config& config) {
  algos::PpoConfig c;
  read_on_policy(config, "ppo", c);
  config.get("ppo.epochs", c.epochs);
  config.get("ppo.minibatches", c.minibatches);
  config.get("ppo.clip", c.clip);
  config.get("ppo.clip_value_loss", c.clip_value_loss);
  config.get("ppo.target_kl", c.target_kl);
  config.finish();
  in_file(config, [&] { algos::validate(c); });
  return c;
}

algos::A2cConfig read_a2c(io::Config& config) {
  algos::A2cConfig c;
  read_on_policy(config, "a2c", c);
  config.get("a2c.sum_losses", c.sum_losses);
  config.finish();
  in_file(config, [&] { algos::validate(c); });
  return c;
}

std::string read_algo(io::Config& config) {
  std::string algo;
  config.get("algo", algo);
  if (algo != "tabular" && algo != "ppo" && algo != "a2c")
    throw InputError(config.source() + ": key 'algo' must be one of tabular, ppo, a2c; got \"" +
                     algo + "\"");
  return algo;
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  in >> one >> five >> fifteen;
  return one.empty() ? "unknown" : one + " " + five + " " + fifteen;
}

std::string duration(double seconds) {
  char text[32];
  const long s = static_cast<long>(seconds);
  if (s >= 3600)
    std::snprintf(text, sizeof text, "%ld:%02ld:%02ld", s / 3600, s / 60 % 60, s % 60);
  else
    std::snprintf(text, sizeof text, "%ld:%02ld", s / 60, s % 60);
  return text;
}

// --- Progress, logs and the summary ---------------------------------------------------------

class Progress final : public algos::TrainObserver {
 public:
  Progress(uint64_t total_steps, std::optional<double> threshold, std::ostream* episodes_csv,
           std::ostream* updates_csv, bool quiet)
      : total_(total_steps),
        threshold_(threshold),
        episodes_csv_(episodes_csv),
        updates_csv_(updates_csv),
        tty_(isatty(STDOUT_FILENO) != 0),
        quiet_(quiet),
        start_(Clock::now()),
        last_print_(start_) {
    if (episodes_csv_) *episodes_csv_ << "step,instance,return,length,terminated\n";
    if (updates_csv_)
      *updates_csv_ << "update,step,lr,policy_loss,value_loss,entropy,approx_kl,clip_fraction,"
                       "grad_norm,mean_return_100,sps\n";
  }

  void on_update(const algos::UpdateStats& u, std::span<const algos::EpisodeRecord> episodes,
                 const algos::PhaseTimes&) override {
    const double now = seconds();
    for (const auto& e : episodes) {
      window_.add(e.episode_return);
      ++episodes_;
      if (episodes_csv_) {
        char line[128];
        std::snprintf(line, sizeof line, "%llu,%u,%.17g,%d,%d\n",
                      static_cast<unsigned long long>(e.step), e.instance, e.episode_return,
                      e.length, e.terminated ? 1 : 0);
        *episodes_csv_ << line;
      }
      if (threshold_ && !steps_to_threshold_ && window_.full() && window_.mean() >= *threshold_) {
        steps_to_threshold_ = e.step;
        seconds_to_threshold_ = now;
      }
    }
    steps_ = u.steps;
    const double sps = now > 0 ? static_cast<double>(u.steps) / now : 0.0;
    if (updates_csv_) {
      char line[320];
      std::snprintf(line, sizeof line, "%llu,%llu,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%s,%.1f\n",
                    static_cast<unsigned long long>(u.update),
                    static_cast<unsigned long long>(u.steps), u.lr, u.policy_loss, u.value_loss,
                    u.entropy, u.approx_kl, u.clip_fraction, u.grad_norm,
                    window_.count() ? std::to_string(window_.mean()).c_str() : "", sps);
      *updates_csv_ << line;
    }
    if (quiet_) return;
    const bool last = u.steps >= total_;
    const double since = std::chrono::duration<double>(Clock::now() - last_print_).count();
    if (!last && since < (tty_ ? 0.1 : 5.0)) return;
    last_print_ = Clock::now();
    const double eta = sps > 0 ? static_cast<double>(total_ - std::min(total_, u.steps)) / sps : 0;
    char ret[32] = "-";
    if (window_.count()) std::snprintf(ret, sizeof ret, "%.1f", window_.mean());
    std::printf("%s%llu/%llu steps (%3.0f%%)  %.3g SPS  return(100) %s  %s elapsed, ETA %s%s",
                tty_ ? "\r\033[K" : "", static_cast<unsigned long long>(u.steps),
                static_cast<unsigned long long>(total_),
                100.0 * static_cast<double>(u.steps) / static_cast<double>(total_), sps, ret,
                duration(now).c_str(), duration(eta).c_str(), tty_ && !last ? "" : "\n");
    std::fflush(stdout);
  }

  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  uint64_t steps() const { return steps_; }
  uint64_t episodes() const { return episodes_; }
  const algos::ReturnWindow& window() const { return window_; }
  std::optional<uint64_t> steps_to_threshold() const { return steps_to_threshold_; }
  double seconds_to_threshold() const { return seconds_to_threshold_; }

 private:
  uint64_t total_;
  std::optional<double> threshold_;
  std::ostream* episodes_csv_;
  std::ostream* updates_csv_;
  bool tty_, quiet_;
  Clock::time_point start_, last_print_;
  algos::ReturnWindow window_{100};
  uint64_t steps_ = 0, episodes_ = 0;
  std::optional<uint64_t> steps_to_threshold_;
  double seconds_to_threshold_ = 0;
};

std::string summary_json(const std::string& algo, const std::string& env_id, uint64_t seed,
                         int threads, const Progress& p, double wall, const std::string& digest) {
  std::ostringstream out;
  out.precision(10);
  out << "{\"algo\": \"" << algo << "\", \"env_id\": \"" << env_id << "\", \"seed\": " << seed
      << ", \"threads\": " << threads << ", \"steps\": " << p.steps()
      << ", \"episodes\": " << p.episodes() << ", \"wall_seconds\": " << wall
      << ", \"steps_per_s\": " << static_cast<double>(p.steps()) / wall
      << ", \"final_mean_return\": ";
  if (p.window().count())
    out << p.window().mean();
  else
    out << "null";
  out << ", \"steps_to_threshold\": ";
  if (p.steps_to_threshold())
    out << *p.steps_to_threshold() << ", \"seconds_to_threshold\": " << p.seconds_to_threshold();
  else
    out << "null, \"seconds_to_threshold\": null";
  out << ", \"digest\": \"" << digest << "\"}";
  return out.str();
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out.flush()) throw InputError(path.string() + ": cannot write");
}

// Trains an on-policy algorithm (Ppo or A2c) and writes its run folder.
template <class Algo, class AlgoConfig>
int train_on_policy(const std::string& algo_name, const AlgoConfig& c, io::Config& config,
                    const TrainOptions& options) {
  const fs::path run = options.out.empty() ? fs::path("runs") / fs::path(options.config_path).stem()
                                           : fs::path(options.out);
  // Everything is written under a temporary name and renamed at the end: a
  // failed or interrupted run never leaves a half-written run folder.
  const fs::path tmp = run.string() + ".tmp-" + std::to_string(::getpid());
  fs::create_directories(tmp);
  try {
    ThreadPool pool(options.threads);
    std::unique_ptr<Algo> built;
    in_file(config, [&] { built = std::make_unique<Algo>(c, pool); });
    Algo& algo = *built;
    const EnvSpec& spec = algo.run().env.spec();
    std::printf("training %s on %s: %zu instances x %zu steps per update, %llu steps, %d threads\n",
                algo_name.c_str(), spec.id.c_str(), c.env.num_envs, c.rollout_steps,
                static_cast<unsigned long long>(algo.run().total_updates * c.steps_per_update()),
                pool.threads());
    std::fflush(stdout);
    std::ofstream episodes_csv(tmp / "episodes.csv"), updates_csv(tmp / "updates.csv");
    Progress progress(algo.run().total_updates * c.steps_per_update(), spec.reward_threshold,
                      &episodes_csv, &updates_csv, false);
    algo.train(&progress);
    const double wall = progress.seconds();
    const std::string digest = algo.run().agent.param_digest().hex();

    write_text(tmp / "config.toml", config.resolved());
    io::H5Writer state((tmp / "final.h5").string());
    state.attribute("lockstep_version", build_info::kVersion);
    state.attribute("git_commit", build_info::kGitCommit);
    state.attribute("isa", build_info::kIsa);
    state.attribute("fp_flags", build_info::kFpFlags);
    state.attribute("config", config.resolved());
    state.write("state", algo.run().state_buffers());
    state.commit();
    const std::string summary =
        summary_json(algo_name, spec.id, c.seed, pool.threads(), progress, wall, digest);
    write_text(tmp / "summary.json", summary + "\n");
    episodes_csv.close();
    updates_csv.close();
    if (fs::exists(run)) fs::remove_all(run);
    fs::rename(tmp, run);

    std::printf("done: %llu steps in %.2f s (%.3g SPS)\n",
                static_cast<unsigned long long>(progress.steps()), wall,
                static_cast<double>(progress.steps()) / wall);
    if (progress.window().count())
      std::printf("  mean return of the last %zu episodes: %.2f\n", progress.window().count(),
                  progress.window().mean());
    if (spec.reward_threshold) {
      if (progress.steps_to_threshold())
        std::printf("  reward threshold %g reached at step %llu (%.2f s)\n", *spec.reward_threshold,
                    static_cast<unsigned long long>(*progress.steps_to_threshold()),
                    progress.seconds_to_threshold());
      else
        std::printf("  reward threshold %g not reached\n", *spec.reward_threshold);
    }
    std::printf("  parameter digest %s\n  run folder: %s\n", digest.c_str(), run.string().c_str());
    if (!options.json_summary.empty()) write_text(options.json_summary, summary + "\n");
  } catch (...) {
    std::error_code ignored;
    fs::remove_all(tmp, ignored);
    throw;
  }
  return 0;
}

std::vector<std::string> with_cli_overrides(const TrainOptions& options) {
  std::vector<std::string> overrides = options.overrides;
  if (options.seed >= 0) overrides.push_back("seed=" + std::to_string(options.seed));
  if (options.total_steps >= 0)
    overrides.push_back("total_steps=" + std::to_string(options.total_steps));
  return overrides;
}

}  // namespace

int train_command(const TrainOptions& options) {
  io::Config config = io::Config::load(options.config_path, with_cli_overrides(options));
  const std::string algo = read_algo(config);
  if (algo == "tabular") {
    TrainOptions tabular = options;
    tabular.overrides = with_cli_overrides(options);
    tabular.seed = tabular.total_steps = -1;  // now overrides
    return train_tabular_command(tabular);
  }
  if (algo == "ppo") return train_on_policy<algos::Ppo>("ppo", read_ppo(config), config, options);
  return train_on_policy<algos::A2c>("a2c", read_a2c(config), config, options);
}

// --- bench train ----------------------------------------------------------------------------

namespace {

template <class Algo, class AlgoConfig>
int bench_on_policy(const std::string& name, AlgoConfig c, const BenchTrainOptions& o) {
  const uint64_t per_update = c.rollout_steps * c.env.num_envs;
  c.total_steps = per_update * (o.warmup_updates + o.updates);
  ThreadPool pool(o.threads);
  Algo algo(c, pool);
  algo.train(nullptr, per_update * o.warmup_updates);
  const algos::PhaseTimes before = algo.run().times;
  const auto start = Clock::now();
  algo.train(nullptr);
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  const algos::PhaseTimes& after = algo.run().times;
  const std::pair<const char*, double> phases[] = {
      {"env", after.env - before.env},
      {"forward", after.forward - before.forward},
      {"backward", after.backward - before.backward},
      {"optimizer", after.optimizer - before.optimizer},
      {"sampling", after.sampling - before.sampling},
      {"advantages", after.advantages - before.advantages},
      {"shuffle", after.shuffle - before.shuffle},
      {"loss", after.loss - before.loss}};
  double timed = 0;
  for (const auto& [phase, seconds] : phases) timed += seconds;
  const double steps = static_cast<double>(per_update * o.updates);
  const double sps = steps / wall;
  if (o.json) {
    std::printf(
        "{\"algo\": \"%s\", \"env_id\": \"%s\", \"num_envs\": %zu, \"threads\": %d, \"updates\": "
        "%zu, \"steps\": %.0f, \"wall_seconds\": %.4f, \"steps_per_s\": %.1f, \"share\": {",
        name.c_str(), c.env.env_id.c_str(), c.env.num_envs, pool.threads(), o.updates, steps, wall,
        sps);
    for (const auto& [phase, seconds] : phases)
      std::printf("\"%s\": %.4f, ", phase, seconds / wall);
    std::printf("\"untimed\": %.4f}, \"load_avg\": \"%s\"}\n", (wall - timed) / wall,
                load_average().c_str());
  } else {
    std::printf("%s on %s: %zu instances, %d threads, %zu updates after %zu warm-up\n",
                name.c_str(), c.env.env_id.c_str(), c.env.num_envs, pool.threads(), o.updates,
                o.warmup_updates);
    std::printf("  %.4g steps/s (%.0f steps in %.3f s), load average %s\n  time:", sps, steps, wall,
                load_average().c_str());
    for (const auto& [phase, seconds] : phases)
      std::printf(" %s %.1f%%,", phase, 100 * seconds / wall);
    std::printf(" untimed %.1f%%\n", 100 * (wall - timed) / wall);
  }
  return 0;
}

}  // namespace

int bench_train_command(const BenchTrainOptions& o) {
  if (o.updates < 1) throw InputError("--updates must be at least 1");
  io::Config config = io::Config::load(o.config_path, o.overrides);
  const std::string algo = read_algo(config);
  if (algo == "ppo") return bench_on_policy<algos::Ppo>("ppo", read_ppo(config), o);
  if (algo == "a2c") return bench_on_policy<algos::A2c>("a2c", read_a2c(config), o);
  throw InputError(o.config_path + ": bench train runs ppo and a2c configs; this one is " + algo);
}

// --- eval -----------------------------------------------------------------------------------

int eval_command(const EvalOptions& o) {
  const fs::path run(o.run_dir);
  if (!fs::is_directory(run)) throw InputError(o.run_dir + ": no such run folder");
  if (o.episodes < 1) throw InputError("--episodes must be at least 1");
  io::Config config = io::Config::load((run / "config.toml").string(), {});
  const std::string algo = read_algo(config);
  algos::OnPolicyConfig c;
  if (algo == "ppo")
    c = read_ppo(config);
  else if (algo == "a2c")
    c = read_a2c(config);
  else
    throw InputError(o.run_dir + ": eval runs ppo and a2c runs; use `lockstep show` for tabular");
  algos::EnvConfig env_config = c.env;
  const algos::NetConfig& net = c.net;
  const uint64_t seed = c.seed;
  // Fresh seeds: a reset and sampling seed the training never used.
  const uint64_t eval_seed =
      o.seed >= 0 ? static_cast<uint64_t>(o.seed) : seed ^ 0x9E3779B97F4A7C15ull;
  env_config.num_envs = o.episodes;  // one episode per instance: no bias to short episodes
  ThreadPool pool(o.threads);
  algos::OnPolicyEnv env(env_config, pool, eval_seed, false);
  algos::ActorCritic agent(net, env.spec(), o.episodes, env_config.shard_size, seed);
  const io::H5Reader state((run / "final.h5").string());
  state.read("state", agent.state_buffers());
  if (env_config.normalize_obs) {
    std::vector<BufferView> stats;
    env.obs_stats().append_state("obs_stats", stats);
    state.read("state", stats);
  }
  env.reset();
  std::vector<algos::EpisodeRecord> finished;
  finished.reserve(o.episodes);
  std::vector<uint8_t> done(o.episodes, 0);
  std::vector<algos::EpisodeRecord> first(o.episodes);
  size_t remaining = o.episodes;
  const uint64_t max_steps = env.env().max_episode_steps() > 0
                                 ? static_cast<uint64_t>(env.env().max_episode_steps())
                                 : 100000;
  for (uint64_t step = 0; remaining > 0 && step < max_steps; ++step) {
    finished.clear();
    env.act(pool, agent, step, o.deterministic, finished);
    for (const auto& e : finished)
      if (!done[e.instance]) {
        done[e.instance] = 1;
        first[e.instance] = e;
        --remaining;
      }
  }
  if (remaining > 0)
    throw std::runtime_error("eval: " + std::to_string(remaining) +
                             " episodes did not end within " + std::to_string(max_steps) +
                             " steps");
  double sum = 0, sum_sq = 0, lo = 1e300, hi = -1e300, length = 0;
  size_t terminated = 0;
  for (const auto& e : first) {
    sum += e.episode_return;
    lo = std::min(lo, e.episode_return);
    hi = std::max(hi, e.episode_return);
    length += e.length;
    terminated += e.terminated;
  }
  const double n = static_cast<double>(o.episodes), mean = sum / n;
  for (const auto& e : first) sum_sq += (e.episode_return - mean) * (e.episode_return - mean);
  const double std = std::sqrt(sum_sq / n);
  if (o.json) {
    std::printf(
        "{\"env_id\": \"%s\", \"episodes\": %zu, \"deterministic\": %s, \"seed\": %llu, "
        "\"mean_return\": %.6g, \"std_return\": %.6g, \"min_return\": %.6g, \"max_return\": %.6g, "
        "\"mean_length\": %.6g, \"terminated_share\": %.4f}\n",
        env_config.env_id.c_str(), o.episodes, o.deterministic ? "true" : "false",
        static_cast<unsigned long long>(eval_seed), mean, std, lo, hi, length / n,
        static_cast<double>(terminated) / n);
  } else {
    std::printf(
        "%s, %zu episodes (%s policy, seed %llu): return %.2f +- %.2f (min %.2f, max "
        "%.2f), mean length %.1f, %zu terminated before the time limit\n",
        env_config.env_id.c_str(), o.episodes, o.deterministic ? "deterministic" : "stochastic",
        static_cast<unsigned long long>(eval_seed), mean, std, lo, hi, length / n, terminated);
  }
  return 0;
}

}  // namespace lockstep::cli
