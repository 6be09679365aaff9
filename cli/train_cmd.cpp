#include "cli/train_cmd.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <memory>
#include <optional>
#include <sstream>
#include <thread>
#include <utility>

#include "algos/a2c.h"
#include "algos/ppo.h"
#include "algos/registry.h"
#include "algos/tabular.h"
#include "cli/bench_kernels.h"
#include "cli/tabular_cmd.h"
#include "engine/build_info.h"
#include "engine/error.h"
#include "envs/registry.h"
#include "io/config.h"
#include "io/config_fields.h"
#include "io/hdf5.h"
#include "io/paths.h"
#include "runner/run_files.h"
#include "runner/run_folder.h"

namespace lockstep::cli {
namespace fs = std::filesystem;
using namespace lockstep::runner;  // run files, run folders
namespace {

using Clock = std::chrono::steady_clock;

// --- Reading configs -------------------------------------------------------------------------

// Validation errors name the config file.
template <class Fn>
void in_file(const io::Config& config, Fn&& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    throw InputError(config.source() + ": " + e.what());
  }
}

// A config struct read through its declared keys (visit_fields), then the
// checks the declarations cannot make.
template <class AlgoConfig>
AlgoConfig read_declared(io::Config& config) {
  AlgoConfig c;
  config.require("env_id");  // no environment is a sensible default
  io::ConfigReader reader(config);
  visit_fields(reader, c);
  config.finish();
  in_file(config, [&] { algos::validate(c); });
  return c;
}

// The resolved config, saved with the run: every declared key with the value
// it trains with, defaults spelled out, so a later build verifies or resumes
// it with the same values even if a default changes.
template <class AlgoConfig>
std::string resolved_text(const std::string& algo, AlgoConfig c) {
  io::ConfigWriter writer;
  writer.add("algo", io::toml_value(algo));
  visit_fields(writer, c);
  return "# resolved by lockstep " + std::string(build_info::kVersion) +
         ": every key, with its default where the config gave none\n" + writer.text();
}

algos::PpoConfig read_ppo(io::Config& config) {
  return read_declared<algos::PpoConfig>(config);
}

algos::A2cConfig read_a2c(io::Config& config) {
  return read_declared<algos::A2cConfig>(config);
}

// The config's `algo`: a registered algorithm (algos/registry.cpp) or tabular.
std::string read_algo(io::Config& config) {
  std::string algo;
  config.get("algo", algo);
  if (algo == "tabular") return algo;
  try {
    algos::find_algorithm(algo);
  } catch (const InputError& e) {
    throw InputError(config.source() + ": key 'algo': " + e.what());
  }
  return algo;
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

// SIGINT and SIGTERM (what cluster schedulers send first) end training after
// the current update, with a final checkpoint; the exit status is 128 + signal.
volatile std::sig_atomic_t interrupted = 0;
extern "C" void on_stop_signal(int signal) {
  interrupted = signal;
}

// Logs every update into the run's log, shows progress and tracks the reward
// threshold.
class Progress {
 public:
  Progress(uint64_t total_steps, std::optional<double> threshold, RunLog& log)
      : total_(total_steps),
        threshold_(threshold),
        log_(log),
        tty_(isatty(STDOUT_FILENO) != 0),
        start_(Clock::now()),
        last_print_(start_) {
    // A resumed run continues the log it was checkpointed with.
    wall_offset_ = log_.updates.empty() ? 0.0 : log_.updates.back().wall_seconds;
    first_steps_ = steps();  // this session's SPS counts from here
    size_t next_update = 0;
    for (const auto& e : log_.episodes) {
      while (next_update < log_.updates.size() && log_.updates[next_update].steps < e.step)
        ++next_update;
      const double wall =
          next_update < log_.updates.size() ? log_.updates[next_update].wall_seconds : 0.0;
      add_episode(e, wall);
    }
  }

  // The trainer's last iteration, appended to the log.
  void on_update(algos::Trainer& trainer) {
    const double now = wall_offset_ + seconds();
    for (const auto& e : trainer.episodes()) {
      log_.episodes.push_back(e);
      add_episode(e, now);
    }
    log_.updates.push_back({trainer.iteration(), trainer.steps(), trainer.digest(), now});
    const auto metrics = trainer.metrics();
    log_.metrics.insert(log_.metrics.end(), metrics.begin(), metrics.end());
    const uint64_t steps = trainer.steps();
    const bool last = steps >= total_;
    const double since = std::chrono::duration<double>(Clock::now() - last_print_).count();
    if (!last && since < (tty_ ? 0.1 : 5.0)) return;
    last_print_ = Clock::now();
    const double sps = static_cast<double>(steps - first_steps_) / std::max(seconds(), 1e-9);
    const double eta = sps > 0 ? static_cast<double>(total_ - std::min(total_, steps)) / sps : 0;
    char ret[32] = "-";
    if (window_.count()) std::snprintf(ret, sizeof ret, "%.1f", window_.mean());
    std::printf("%s%llu/%llu steps (%3.0f%%)  %.3g SPS  return(100) %s  %s elapsed, ETA %s%s",
                tty_ ? "\r\033[K" : "", static_cast<unsigned long long>(steps),
                static_cast<unsigned long long>(total_),
                100.0 * static_cast<double>(steps) / static_cast<double>(total_), sps, ret,
                duration(now).c_str(), duration(eta).c_str(), tty_ && !last ? "" : "\n");
    std::fflush(stdout);
  }

  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  double wall() const { return wall_offset_ + seconds(); }
  uint64_t steps() const { return log_.updates.empty() ? 0 : log_.updates.back().steps; }
  uint64_t episodes() const { return log_.episodes.size(); }
  const algos::ReturnWindow& window() const { return window_; }
  std::optional<uint64_t> steps_to_threshold() const {
    return reached_ ? std::optional<uint64_t>(steps_to_threshold_) : std::nullopt;
  }
  double seconds_to_threshold() const { return seconds_to_threshold_; }

 private:
  void add_episode(const algos::EpisodeRecord& e, double wall) {
    window_.add(e.episode_return);
    if (threshold_ && !reached_ && window_.full() && window_.mean() >= *threshold_) {
      reached_ = true;
      steps_to_threshold_ = e.step;
      seconds_to_threshold_ = wall;
    }
  }

  uint64_t total_;
  std::optional<double> threshold_;
  RunLog& log_;
  bool tty_;
  Clock::time_point start_, last_print_;
  double wall_offset_ = 0;
  uint64_t first_steps_ = 0;
  algos::ReturnWindow window_{100};
  bool reached_ = false;  // (a plain flag: GCC 12 warns falsely on an optional here)
  uint64_t steps_to_threshold_ = 0;
  double seconds_to_threshold_ = 0;
};

std::string summary_json(const std::string& algo, const std::string& env_id, uint64_t seed,
                         int threads, const Progress& p, const std::string& digest) {
  const double wall = p.wall();
  std::ostringstream out;
  out.precision(10);
  out << "{\"kind\": \"lockstep summary\", \"algo\": \"" << algo << "\", \"env_id\": \"" << env_id
      << "\", \"seed\": " << seed << ", \"threads\": " << threads << ", \"steps\": " << p.steps()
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
  io::write_file_atomic(path, text);
}

struct SessionOptions {
  fs::path run;  // the run folder (for a new run: where it will be)
  int threads = 0;
  uint64_t checkpoint_every = 0;  // updates; 0: a tenth of the run
  uint64_t until_step = 0;        // 0: the config's total_steps
  std::string json_summary;
  bool resume = false;      // continue the run in `run` (from resume_from, or from step 0)
  std::string resume_from;  // a checkpoint path; empty: the run has none yet
  bool force = false;       // a new run may replace an existing run folder
};

// Trains (or resumes) any registered algorithm in its run folder: checkpoints
// every `checkpoint_every` iterations and at the end, run.h5 rewritten with each.
int run_session(const std::string& algo_name, const algos::AlgorithmConfig& c,
                const std::string& config_text, const io::Config& config, const SessionOptions& o) {
  ThreadPool pool(o.threads);
  std::unique_ptr<algos::Trainer> trainer;
  in_file(config, [&] { trainer = c.trainer(pool); });
  algos::Trainer& run = *trainer;
  const std::vector<BufferView> state = run.state();  // the buffers never move
  const EnvSpec& spec = run.env_spec();
  RunLog log;
  log.metric_names = run.metric_names();
  const RunInfo info{algo_name, config_text, c.seed(), pool.threads()};
  // A new run claims its folder only now, with the config valid and the
  // algorithm built; with --force it is written beside the old one, which it
  // replaces at the end.
  std::optional<OutputFolder> folder;
  io::FolderLock lock;
  fs::path dir = o.run;  // where this session writes
  if (o.resume) {
    lock = io::FolderLock(o.run);
    remove_stale_temporaries(o.run);
    if (!o.resume_from.empty()) {
      load_checkpoint(o.run, o.resume_from, state, &log);
      if (log.updates.size() != run.iteration() || log.metric_names != run.metric_names() ||
          (!log.updates.empty() && !(log.updates.back().digest == run.digest())))
        throw InputError(o.resume_from + ": its state does not match its log (update " +
                         std::to_string(run.iteration()) + ")" +
                         previous_checkpoint_hint(o.run, o.resume_from));
    }
    std::printf("resuming %s on %s from %s (update %llu, step %llu), %d threads\n",
                algo_name.c_str(), spec.id.c_str(),
                o.resume_from.empty() ? "the start (no checkpoint yet)" : o.resume_from.c_str(),
                static_cast<unsigned long long>(run.iteration()),
                static_cast<unsigned long long>(run.steps()), pool.threads());
  } else {
    folder.emplace(o.run, o.force, true, require_lockstep_run);
    dir = folder->path();
    fs::create_directories(dir / "checkpoints");
    write_text(dir / "config.toml", config_text);
    write_run_file(dir / "run.h5", info, log, "");  // the folder is a lockstep run from here on
    std::printf(
        "training %s on %s: %llu steps per update, %llu steps, %d threads\n", algo_name.c_str(),
        spec.id.c_str(), static_cast<unsigned long long>(run.steps_per_iteration()),
        static_cast<unsigned long long>(run.planned_iterations() * run.steps_per_iteration()),
        pool.threads());
    if (folder->replacing())
      std::printf("  writing in %s; it replaces %s when the run ends\n", dir.c_str(),
                  o.run.c_str());
  }
  std::fflush(stdout);
  // The log grows only by episodes during training.
  log.updates.reserve(run.planned_iterations());
  log.metrics.reserve(run.planned_iterations() * log.metric_names.size());
  const uint64_t every = o.checkpoint_every ? o.checkpoint_every
                                            : std::max<uint64_t>(1, run.planned_iterations() / 10);
  // Checkpoints are written by a background thread from a snapshot of the
  // state and the logs, so training waits only for the copy (and for the
  // previous write, if it is still going). One HDF5 user at a time.
  uint64_t checkpointed = run.iteration(), checkpoints = 0;
  double checkpoint_seconds = 0;  // training-thread time spent on checkpoints (logging only)
  std::thread writer;
  std::exception_ptr writer_error;
  auto wait_for_writer = [&] {
    if (writer.joinable()) writer.join();
    if (writer_error) std::rethrow_exception(std::exchange(writer_error, nullptr));
  };
  auto checkpoint = [&] {
    const auto start = Clock::now();
    wait_for_writer();
    struct Snapshot {
      std::vector<std::vector<uint8_t>> bytes;
      std::vector<BufferView> views;
      RunLog log;
      uint64_t update, steps;
    };
    auto snap = std::make_shared<Snapshot>();
    for (const BufferView& b : state) {
      const auto* p = static_cast<const uint8_t*>(b.data);
      snap->bytes.emplace_back(p, p + b.count * dtype_size(b.dtype));
      snap->views.push_back({b.name, b.dtype, snap->bytes.back().data(), b.count, b.part});
    }
    snap->log = log;
    snap->update = run.iteration();
    snap->steps = run.steps();
    writer = std::thread([snap, &info, &dir, &writer_error] {
      try {
        const fs::path path = checkpoint_path(dir, snap->steps);
        // run.h5 first: it then always holds the logs of the newest checkpoint.
        write_run_file(dir / "run.h5", info, snap->log, path.filename().string());
        write_checkpoint(path, info, snap->views, snap->log, snap->update, snap->steps);
      } catch (...) {
        writer_error = std::current_exception();
      }
    });
    checkpointed = run.iteration();
    ++checkpoints;
    checkpoint_seconds += std::chrono::duration<double>(Clock::now() - start).count();
  };
  const uint64_t per_update = run.steps_per_iteration();
  const uint64_t total_steps = run.planned_iterations() * per_update;
  // Training stops at the end of an update: --until-step is rounded up to one.
  const uint64_t until =
      o.until_step ? std::min(total_steps, o.until_step / per_update * per_update +
                                               (o.until_step % per_update ? per_update : 0))
                   : total_steps;
  if (o.until_step && until != o.until_step)
    std::printf("  --until-step %llu is rounded up to the end of an update: step %llu\n",
                static_cast<unsigned long long>(o.until_step),
                static_cast<unsigned long long>(until));
  Progress progress(until, spec.reward_threshold, log);
  const uint64_t start_steps = run.steps();
  interrupted = 0;
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  try {
    while (run.more(o.until_step) && !interrupted) {
      run.iterate();
      progress.on_update(run);
      if (run.iteration() % every == 0) checkpoint();
    }
  } catch (...) {
    if (writer.joinable()) writer.join();
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (checkpointed != run.iteration()) checkpoint();
  wait_for_writer();
  if (folder) folder->commit();  // a replacement takes the old run's place (interrupted too)
  const std::string digest = run.param_digest().hex();
  if (interrupted) {
    std::printf(
        "\ninterrupted (%s) at step %llu: checkpoint written; continue with `lockstep resume %s`\n",
        interrupted == SIGTERM ? "SIGTERM" : "SIGINT", static_cast<unsigned long long>(run.steps()),
        o.run.c_str());
    return 128 + interrupted;
  }
  const std::string summary =
      summary_json(algo_name, spec.id, c.seed(), pool.threads(), progress, digest);
  write_text(o.run / "summary.json", summary + "\n");
  const double wall = progress.seconds();
  const uint64_t session_steps = run.steps() - start_steps;
  std::printf("done: %llu steps (%llu in this session, %.2f s, %.3g SPS)\n",
              static_cast<unsigned long long>(run.steps()),
              static_cast<unsigned long long>(session_steps), wall,
              static_cast<double>(session_steps) / wall);
  std::printf("  %llu checkpoints (every %llu updates) took %.3f s, %.2f%% of the session\n",
              static_cast<unsigned long long>(checkpoints), static_cast<unsigned long long>(every),
              checkpoint_seconds, 100.0 * checkpoint_seconds / wall);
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
  std::printf("  parameter digest %s\n  run folder: %s\n", digest.c_str(), o.run.c_str());
  if (!o.json_summary.empty()) write_text(o.json_summary, summary + "\n");
  return 0;
}

std::vector<std::string> with_cli_overrides(const TrainOptions& options) {
  std::vector<std::string> overrides = options.overrides;
  if (options.seed >= 0) overrides.push_back("seed=" + std::to_string(options.seed));
  if (options.total_steps >= 0)
    overrides.push_back("total_steps=" + std::to_string(options.total_steps));
  return overrides;
}

// A registered algorithm's config, read through its declared keys and
// validated (the file named in errors), with its resolved text.
std::unique_ptr<algos::AlgorithmConfig> read_registered(io::Config& config, const std::string& algo,
                                                        std::string* resolved = nullptr) {
  std::unique_ptr<algos::AlgorithmConfig> c = algos::find_algorithm(algo).new_config();
  config.require("env_id");  // no environment is a sensible default
  io::ConfigReader reader(config);
  c->visit(reader);
  config.finish();
  in_file(config, [&] { c->validate(); });
  if (resolved) {
    io::ConfigWriter writer;
    writer.add("algo", io::toml_value(algo));
    c->visit(writer);
    *resolved = "# resolved by lockstep " + std::string(build_info::kVersion) +
                ": every key, with its default where the config gave none\n" + writer.text();
  }
  return c;
}

// Starts (or resumes) a parsed config's run.
int start_session(io::Config& config, const std::string& algo, const SessionOptions& o) {
  if (algo == "tabular")
    throw InputError(config.source() + ": a tabular run has no checkpoints to resume");
  std::string resolved;
  const auto c = read_registered(config, algo, &resolved);
  return run_session(algo, *c, resolved, config, o);
}

// The output checks, before anything is read: no protected path; an existing
// run folder only with --force and only if it is lockstep's; a summary file
// only over a summary lockstep wrote.
void check_outputs(const std::optional<fs::path>& run, bool force,
                   const std::string& json_summary) {
  if (run) {
    io::refuse_protected(*run, "--out");
    if (fs::exists(fs::symlink_status(*run))) {
      if (!force)
        throw InputError(run->string() +
                         ": already exists (resume it with `lockstep resume`, or pass --force to "
                         "replace it)");
      require_lockstep_run(*run);
    }
  }
  if (!json_summary.empty()) {
    io::refuse_protected(json_summary, "--json-summary");
    require_replaceable_file(json_summary, "lockstep summary", "--json-summary");
  }
}

bool has_checkpoint(const fs::path& run) {
  std::error_code error;
  for (const auto& e : fs::directory_iterator(run / "checkpoints", error))
    if (checkpoint_steps(e.path().filename().string())) return true;
  return false;
}

}  // namespace

std::unique_ptr<algos::AlgorithmConfig> read_registered_config(io::Config& config,
                                                               const std::string& algo) {
  return read_registered(config, algo);
}

int help_config_command(const std::string& algo) {
  io::ConfigHelp help;
  std::string summary;
  if (algo == "tabular") {
    algos::TabularConfig c;
    visit_fields(help, c);
    summary = "the book's tabular TD methods, batched over independent agents";
  } else {
    const algos::Algorithm& a = algos::find_algorithm(algo);
    a.new_config()->visit(help);
    summary = a.summary;
  }
  std::printf("algo = \"%s\"\n    %s\n%s", algo.c_str(), summary.c_str(), help.text().c_str());
  return 0;
}

int train_command(const TrainOptions& options) {
  // Where it writes is checked before anything is read.
  const fs::path out = options.out ? fs::path(*options.out)
                                   : fs::path("runs") / fs::path(options.config_path).stem();
  check_outputs(out, options.force, options.json_summary);
  io::Config config = io::Config::load(options.config_path, with_cli_overrides(options));
  const std::string algo = read_algo(config);
  if (algo == "tabular") {
    TrainOptions tabular = options;
    tabular.overrides = with_cli_overrides(options);
    tabular.seed = tabular.total_steps = -1;  // now overrides
    tabular.out = out.string();
    return train_tabular_command(tabular);
  }
  SessionOptions o;
  o.run = out;
  o.threads = options.threads;
  o.checkpoint_every = options.checkpoint_every;
  o.json_summary = options.json_summary;
  o.force = options.force;
  return start_session(config, algo, o);
}

int resume_command(const ResumeOptions& r) {
  const fs::path run(r.run_dir);
  if (!r.json_summary.empty()) check_outputs(std::nullopt, false, r.json_summary);
  if (!fs::is_directory(run)) throw InputError(r.run_dir + ": no such run folder");
  // The run's own config (run.h5), never the editable config.toml.
  const io::H5Reader file((run / "run.h5").string());
  if (file_kind(file) != "lockstep run") throw InputError(file.path() + ": not a run file");
  const std::string text = file.attribute("config");
  std::string checkpoint;
  if (!r.from.empty() || has_checkpoint(run))
    checkpoint = find_checkpoint(run, r.from).string();
  else if (file.attribute("updates") != "0")
    throw InputError(file.path() + ": records " + file.attribute("updates") +
                     " updates, but no checkpoint is left in " + (run / "checkpoints").string());
  io::Config config = io::Config::parse(text, file.path() + " (stored config)");
  const std::string algo = read_algo(config);
  SessionOptions o;
  o.run = run;
  o.threads = r.threads;
  o.checkpoint_every = r.checkpoint_every;
  o.until_step = r.until_step;
  o.json_summary = r.json_summary;
  o.resume = true;
  o.resume_from = checkpoint;
  return start_session(config, algo, o);
}

// --- bench train ----------------------------------------------------------------------------

namespace {

// Reads, and with `set` replaces, the whole-number key `key` of any config.
class WholeNumberKey final : public config::FieldVisitor {
 public:
  WholeNumberKey(std::string key, std::optional<uint64_t> set) : key_(std::move(key)), set_(set) {}
  using FieldVisitor::operator();
  void field(const std::string& k, uint64_t& v, const char*, const config::Range&) override {
    if (k != key_) return;
    if (set_) v = *set_;
    value = v;
  }
  void field(const std::string&, double&, const char*, const config::Range&) override {}
  void field(const std::string&, int&, const char*, const config::Range&) override {}
  void field(const std::string&, bool&, const char*) override {}
  void field(const std::string&, std::string&, const char*, const config::OneOf&) override {}
  void field(const std::string&, std::vector<uint64_t>&, const char*) override {}
  void field(const std::string&, std::vector<std::pair<int, int>>&, const char*) override {}
  std::optional<uint64_t> value;

 private:
  std::string key_;
  std::optional<uint64_t> set_;
};

int bench_session(const std::string& name, io::Config& config, const BenchTrainOptions& o) {
  // Room for a warm-up of up to 1000 updates when --warmup-seconds asks for
  // more than --warmup (the timings only; no result of the run is kept).
  constexpr size_t kMaxTimedWarmup = 1000;
  const auto c = read_registered(config, name);
  ThreadPool pool(o.threads);
  // The budget: the warm-up and the timed updates (total_steps set to them).
  const uint64_t per_update = c->trainer(pool)->steps_per_iteration();
  WholeNumberKey total("total_steps",
                       per_update * (std::max(o.warmup_updates, kMaxTimedWarmup) + o.updates));
  c->visit(total);
  if (!total.value) throw InputError(config.source() + ": bench train needs a total_steps key");
  in_file(config, [&] { c->validate(); });
  const std::unique_ptr<algos::Trainer> trainer = c->trainer(pool);
  WholeNumberKey num_envs("num_envs", std::nullopt);
  c->visit(num_envs);
  const std::string env_id = trainer->env_spec().id;
  const size_t envs = num_envs.value.value_or(0);
  const auto warmup_start = Clock::now();
  size_t warmup = 0;
  while (warmup < o.warmup_updates ||
         (warmup < kMaxTimedWarmup &&
          std::chrono::duration<double>(Clock::now() - warmup_start).count() < o.warmup_seconds)) {
    trainer->iterate();
    ++warmup;
  }
  const algos::PhaseTimes before = trainer->times();
  const auto start = Clock::now();
  for (size_t k = 0; k < o.updates; ++k) trainer->iterate();
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  const algos::PhaseTimes& after = trainer->times();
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
        "{\"algo\": \"%s\", \"env_id\": \"%s\", \"num_envs\": %zu, \"threads\": %d, "
        "\"warmup_updates\": %zu, \"updates\": %zu, \"steps\": %.0f, \"wall_seconds\": %.4f, "
        "\"steps_per_s\": %.1f, \"share\": {",
        name.c_str(), env_id.c_str(), envs, pool.threads(), warmup, o.updates, steps, wall, sps);
    for (const auto& [phase, seconds] : phases)
      std::printf("\"%s\": %.4f, ", phase, seconds / wall);
    std::printf("\"untimed\": %.4f}, \"load_avg\": \"%s\"}\n", (wall - timed) / wall,
                load_average().c_str());
  } else {
    std::printf("%s on %s: %zu instances, %d threads, %zu updates after %zu warm-up\n",
                name.c_str(), env_id.c_str(), envs, pool.threads(), o.updates, warmup);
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
  if (algo == "tabular")
    throw InputError(o.config_path + ": bench train runs ppo and a2c configs; this one is tabular");
  return bench_session(algo, config, o);
}

algos::PpoConfig read_ppo_config(const std::string& text, const std::string& source) {
  io::Config config = io::Config::parse(text, source);
  if (read_algo(config) != "ppo") throw InputError(source + ": not a ppo config");
  return read_ppo(config);
}

algos::A2cConfig read_a2c_config(const std::string& text, const std::string& source) {
  io::Config config = io::Config::parse(text, source);
  if (read_algo(config) != "a2c") throw InputError(source + ": not an a2c config");
  return read_a2c(config);
}

// --- verify ----------------------------------------------------------------------------------

namespace {

// Compares each iteration's state digest and log (its row and the episodes
// that ended in it, through the log digest chain) with the stored run.
class ChainCheck {
 public:
  ChainCheck(const std::vector<LogRow>& chain, const RunLog& stored, uint64_t start)
      : chain_(chain), log_chain_(log_chain(stored)) {
    if (start > 0) previous_log_ = log_chain_[start - 1];
  }
  void on_update(algos::Trainer& trainer) {
    const size_t k = static_cast<size_t>(trainer.iteration() - 1);
    if (k >= chain_.size()) return;
    previous_log_ = log_digest(previous_log_, trainer.iteration(), trainer.steps(),
                               trainer.metrics(), trainer.episodes());
    const algos::StateDigest digest = trainer.digest();
    if (!(digest == chain_[k].digest)) {
      first_bad_ = trainer.iteration();
      bad_digest_ = digest;
    } else if (!(previous_log_ == log_chain_[k])) {
      first_bad_ = trainer.iteration();
      log_differs_ = true;
    }
    last_ = trainer.iteration();
  }
  bool done() const { return first_bad_ != 0 || last_ >= chain_.size(); }
  uint64_t first_bad() const { return first_bad_; }
  bool log_differs() const { return log_differs_; }
  uint64_t last() const { return last_; }
  const algos::StateDigest& bad_digest() const { return bad_digest_; }

 private:
  const std::vector<LogRow>& chain_;
  const std::vector<Digest128> log_chain_;
  Digest128 previous_log_;
  uint64_t first_bad_ = 0, last_ = 0;
  bool log_differs_ = false;
  algos::StateDigest bad_digest_;
};

std::string differing_parts(const algos::StateDigest& rerun, const algos::StateDigest& stored) {
  std::string parts;
  auto add = [&](const char* name, const Digest128& x, const Digest128& y) {
    if (!(x == y))
      parts += std::string(parts.empty() ? "" : "; ") + name + ": re-run " + x.hex() + ", stored " +
               y.hex();
  };
  add("parameters", rerun.parameters, stored.parameters);
  add("optimizer", rerun.optimizer, stored.optimizer);
  add("environment", rerun.environment, stored.environment);
  add("rng", rerun.rng, stored.rng);
  if (parts.empty()) add("the whole-state digest only", rerun.total, stored.total);
  return parts;
}

int verify_session(const algos::AlgorithmConfig& c, const io::Config& config, const RunLog& stored,
                   const VerifyOptions& o, const fs::path& run_dir) {
  ThreadPool pool(o.threads);
  std::unique_ptr<algos::Trainer> trainer;
  in_file(config, [&] { trainer = c.trainer(pool); });
  algos::Trainer& run = *trainer;
  std::vector<LogRow> chain = stored.updates;
  if (o.until_step)
    while (!chain.empty() && chain.back().steps > o.until_step) chain.pop_back();
  uint64_t start = 0;
  if (!o.from_checkpoint.empty()) {
    const fs::path path = find_checkpoint(run_dir, o.from_checkpoint);
    load_checkpoint(run_dir, path, run.state());
    start = run.iteration();
    if (start == 0 || start > stored.updates.size())
      throw InputError(path.string() + ": its update " + std::to_string(start) +
                       " is not in the run's digest chain");
    const algos::StateDigest loaded = run.digest();
    if (!(loaded == stored.updates[start - 1].digest)) {
      std::printf("checkpoint %s does not match the run: update %llu differs (%s)\n",
                  path.filename().c_str(), static_cast<unsigned long long>(start),
                  differing_parts(loaded, stored.updates[start - 1].digest).c_str());
      return 1;
    }
  }
  if (start >= chain.size()) {
    std::printf("reproduced 0 updates (nothing after update %llu to check)\n",
                static_cast<unsigned long long>(start));
    return 0;
  }
  ChainCheck check(chain, stored, start);
  while (run.more(0) && !check.done()) {
    run.iterate();
    check.on_update(run);
  }
  if (check.log_differs()) {
    std::printf(
        "update %llu differs from the run (log: its row in updates/ or the episodes that "
        "ended in it; the state digests agree)\n",
        static_cast<unsigned long long>(check.first_bad()));
    return 1;
  }
  if (check.first_bad()) {
    const auto& want = chain[check.first_bad() - 1].digest;
    std::printf("update %llu differs from the run (%s)\n",
                static_cast<unsigned long long>(check.first_bad()),
                differing_parts(check.bad_digest(), want).c_str());
    return 1;
  }
  if (check.last() < chain.size()) {
    std::printf("the run's chain has %zu updates, the re-run stopped after %llu\n", chain.size(),
                static_cast<unsigned long long>(check.last()));
    return 1;
  }
  std::printf("reproduced %llu updates (%llu to %llu) with %d threads\n",
              static_cast<unsigned long long>(chain.size() - start),
              static_cast<unsigned long long>(start + 1),
              static_cast<unsigned long long>(chain.size()), pool.threads());
  return 0;
}

}  // namespace

int verify_command(const VerifyOptions& o) {
  const fs::path run(o.run_dir);
  if (!fs::is_directory(run)) throw InputError(o.run_dir + ": no such run folder");
  const io::H5Reader file((run / "run.h5").string());
  if (file_kind(file) != "lockstep run") throw InputError(file.path() + ": not a run file");
  const RunLog stored = read_log(file);
  io::Config config = io::Config::parse(file.attribute("config"), file.path() + " (stored config)");
  const std::string algo = read_algo(config);
  if (algo == "tabular") throw InputError(file.path() + ": verify runs ppo and a2c runs");
  return verify_session(*read_registered(config, algo), config, stored, o, run);
}

// --- inspect ---------------------------------------------------------------------------------

namespace {
void list_members(const io::H5Reader& f) {
  for (const auto& m : f.tree()) {
    const std::string name = m.path.substr(m.path.rfind('/') + 1);
    if (m.kind == "group") {
      std::printf("  %*s%s/\n", 2 * (m.depth + 1), "", name.c_str());
      continue;
    }
    if (m.kind != "dataset") {
      std::printf("  %*s%-28s (%s)\n", 2 * (m.depth + 1), "", name.c_str(), m.kind.c_str());
      continue;
    }
    std::string shape;
    for (uint64_t d : f.dims(m.path)) shape += (shape.empty() ? "" : " x ") + std::to_string(d);
    std::printf("  %*s%-28s [%s]\n", 2 * (m.depth + 1), "", name.c_str(), shape.c_str());
  }
}
}  // namespace

int inspect_command(const std::string& path) {
  const io::H5Reader f(path);
  const std::string kind = f.has_attribute("", "kind") ? f.attribute("kind") : "HDF5 file";
  std::printf("%s: %s\n", path.c_str(), kind.c_str());
  for (const char* name : {"lockstep_version", "git_commit", "isa", "fp_flags", "algo", "seed",
                           "threads", "update", "updates", "steps", "last_checkpoint"})
    if (f.has_attribute("", name)) std::printf("  %-16s %s\n", name, f.attribute(name).c_str());
  if (f.has("episodes/step"))
    std::printf("  %-16s %llu\n", "episodes",
                static_cast<unsigned long long>(f.dims("episodes/step")[0]));
  if (f.has_attribute("", "config")) {
    io::Config config = io::Config::parse(f.attribute("config"), path + " (stored config)");
    std::string env_id;
    uint64_t num_envs = 0, total_steps = 0;
    config.get("env_id", env_id);
    config.get("num_envs", num_envs);
    config.get("total_steps", total_steps);
    std::printf("  %-16s %s, %llu instances, %llu steps\n", "config", env_id.c_str(),
                static_cast<unsigned long long>(num_envs),
                static_cast<unsigned long long>(total_steps));
  }
  std::printf("  datasets:\n");
  list_members(f);
  return 0;
}

// --- eval -----------------------------------------------------------------------------------

int eval_command(const EvalOptions& o) {
  const fs::path run(o.run_dir);
  if (!fs::is_directory(run)) throw InputError(o.run_dir + ": no such run folder");
  if (o.episodes < 1) throw InputError("--episodes must be at least 1");
  // The run's own config (run.h5), never the editable config.toml.
  const io::H5Reader file((run / "run.h5").string());
  if (file_kind(file) != "lockstep run") throw InputError(file.path() + ": not a run file");
  if (file.attribute("algo") == "tabular")
    throw InputError(o.run_dir + ": eval runs ppo and a2c runs; use `lockstep show` for tabular");
  io::Config config = io::Config::parse(file.attribute("config"), file.path() + " (stored config)");
  const auto c = read_registered(config, read_algo(config));
  // The run's seed (or --seed) with evaluation's own stream purposes: states
  // and draws the training never saw.
  const uint64_t eval_seed = o.seed >= 0 ? static_cast<uint64_t>(o.seed) : c->seed();
  ThreadPool pool(o.threads);
  // One episode per instance: no bias to short episodes.
  const std::unique_ptr<algos::Actor> actor =
      c->actor(pool, o.episodes, eval_seed, algos::ActorUse::Evaluation);
  load_checkpoint(run, find_checkpoint(run), actor->checkpoint_buffers());
  actor->reset();
  WrappedVectorEnv& env = actor->env();
  const bool discrete = actor->env_spec().action_space.is_discrete();
  std::vector<int32_t> int_actions(discrete ? o.episodes : 0);
  std::vector<float> float_actions(discrete ? 0 : o.episodes * env.action_dim());
  std::vector<uint8_t> done(o.episodes, 0);
  std::vector<algos::EpisodeRecord> first(o.episodes);
  size_t remaining = o.episodes;
  const uint64_t max_steps =
      env.max_episode_steps() > 0 ? static_cast<uint64_t>(env.max_episode_steps()) : 100000;
  for (uint64_t step = 0; remaining > 0 && step < max_steps; ++step) {
    actor->draw_actions(step, o.deterministic, int_actions, float_actions);
    if (discrete)
      actor->step(std::span<const int32_t>(int_actions));
    else
      actor->step(std::span<const float>(float_actions));
    for (const EpisodeEnd& e : env.finished_episodes())
      if (!done[e.instance]) {
        done[e.instance] = 1;
        first[e.instance] = {(step + 1) * o.episodes, e.instance, e.length, e.episode_return,
                             e.terminated};
        --remaining;
      }
  }
  if (remaining > 0)
    throw InputError("eval: " + std::to_string(remaining) + " episodes did not end within " +
                     std::to_string(max_steps) + " steps");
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
        actor->env_spec().id.c_str(), o.episodes, o.deterministic ? "true" : "false",
        static_cast<unsigned long long>(eval_seed), mean, std, lo, hi, length / n,
        static_cast<double>(terminated) / n);
  } else {
    std::printf(
        "%s, %zu episodes (%s policy, seed %llu): return %.2f +- %.2f (min %.2f, max "
        "%.2f), mean length %.1f, %zu terminated before the time limit\n",
        actor->env_spec().id.c_str(), o.episodes, o.deterministic ? "deterministic" : "stochastic",
        static_cast<unsigned long long>(eval_seed), mean, std, lo, hi, length / n, terminated);
  }
  return 0;
}

}  // namespace lockstep::cli
