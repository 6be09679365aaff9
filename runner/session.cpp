#include "runner/session.h"

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <exception>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include "algos/registry.h"
#include "engine/build_info.h"
#include "engine/error.h"
#include "io/config_fields.h"
#include "io/hdf5.h"
#include "io/paths.h"
#include "runner/run_files.h"
#include "runner/run_folder.h"

namespace lockstep::runner {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

// Set by SIGINT and SIGTERM during a session's training loop.
volatile std::sig_atomic_t stop_signal = 0;
extern "C" void on_stop_signal(int signal) {
  stop_signal = signal;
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

}  // namespace

// --- Configs ---------------------------------------------------------------------------------

std::string read_algo(io::Config& config) {
  std::string algo;
  config.get("algo", algo);
  try {
    algos::find_algorithm(algo);
  } catch (const InputError& e) {
    throw InputError(config.source() + ": key 'algo': " + e.what());
  }
  return algo;
}

std::unique_ptr<algos::AlgorithmConfig> read_algorithm_config(io::Config& config,
                                                              const std::string& algo) {
  std::unique_ptr<algos::AlgorithmConfig> c = algos::find_algorithm(algo).new_config();
  config.require("env_id");  // no environment is a sensible default
  io::ConfigReader reader(config);
  c->visit(reader);
  config.finish();
  in_file(config, [&] { c->validate(); });
  return c;
}

std::string resolved_config_text(const std::string& algo, algos::AlgorithmConfig& config) {
  io::ConfigWriter writer;
  writer.add("algo", io::toml_value(algo));
  config.visit(writer);
  return "# resolved by lockstep " + std::string(build_info::kVersion) +
         ": every key, with its default where the config gave none\n" + writer.text();
}

std::string stored_config(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string() + ": no such run folder");
  const io::H5Reader file((dir / "run.h5").string());
  if (file_kind(file) != "lockstep run") throw InputError(file.path() + ": not a run file");
  return file.attribute("config");
}

std::string stored_config_source(const fs::path& dir) {
  return (dir / "run.h5").string() + " (stored config)";
}

StoredRun open_run(const fs::path& dir) {
  std::string text = stored_config(dir);
  io::Config config = io::Config::parse(text, stored_config_source(dir));
  std::string algo = read_algo(config);
  auto algorithm = read_algorithm_config(config, algo);
  return {dir, std::move(text), std::move(config), std::move(algo), std::move(algorithm)};
}

std::unique_ptr<algos::Trainer> make_trainer(const algos::AlgorithmConfig& config,
                                             const io::Config& source, ThreadPool& pool) {
  std::unique_ptr<algos::Trainer> trainer;
  in_file(source, [&] { trainer = config.trainer(pool); });
  return trainer;
}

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

// --- Sessions --------------------------------------------------------------------------------

namespace {

// Appends every iteration to the run's log, tracks the mean return of the
// last 100 episodes and the reward threshold, and reports progress.
class Tracker {
 public:
  Tracker(uint64_t goal_steps, uint64_t goal_iterations, std::optional<double> threshold,
          RunLog& log)
      : goal_steps_(goal_steps),
        goal_iterations_(goal_iterations),
        threshold_(threshold),
        log_(log),
        start_(Clock::now()) {
    // A resumed run continues the log it was checkpointed with.
    wall_offset_ = log_.updates.empty() ? 0.0 : log_.updates.back().wall_seconds;
    first_steps_ = steps();  // this session's rate counts from here
    first_iteration_ = log_.updates.size();
    size_t next_update = 0;
    for (const auto& e : log_.episodes) {
      while (next_update < log_.updates.size() && log_.updates[next_update].steps < e.step)
        ++next_update;
      const double wall =
          next_update < log_.updates.size() ? log_.updates[next_update].wall_seconds : 0.0;
      add_episode(e, wall);
    }
  }

  Progress on_iteration(algos::Trainer& trainer) {
    const double now = wall();
    for (const auto& e : trainer.episodes()) {
      log_.episodes.push_back(e);
      add_episode(e, now);
    }
    log_.updates.push_back({trainer.iteration(), trainer.steps(), trainer.digest(), now});
    const auto metrics = trainer.metrics();
    log_.metrics.insert(log_.metrics.end(), metrics.begin(), metrics.end());
    Progress p;
    p.iteration = trainer.iteration();
    p.planned_iterations = trainer.planned_iterations();
    p.steps = trainer.steps();
    p.total_steps = goal_steps_;
    // Of the session's goal: by steps where the goal is known in steps, by
    // iterations otherwise.
    const double done_share =
        goal_steps_ ? static_cast<double>(p.steps) / static_cast<double>(goal_steps_)
                    : static_cast<double>(p.iteration) / static_cast<double>(goal_iterations_);
    p.fraction = std::min(1.0, done_share);
    p.last = !trainer.more(0) || (goal_steps_ && p.steps >= goal_steps_);
    const double session = seconds();
    p.steps_per_second = static_cast<double>(p.steps - first_steps_) / std::max(session, 1e-9);
    p.elapsed_seconds = now;
    const double session_share =
        goal_steps_
            ? static_cast<double>(p.steps - first_steps_) /
                  static_cast<double>(std::max(goal_steps_ - first_steps_, uint64_t{1}))
            : static_cast<double>(p.iteration - first_iteration_) /
                  static_cast<double>(std::max(goal_iterations_ - first_iteration_, uint64_t{1}));
    p.eta_seconds = session_share > 0 ? session * (1 - std::min(1.0, session_share)) /
                                            std::min(1.0, session_share)
                                      : 0;
    if (window_.count()) p.mean_return = window_.mean();
    return p;
  }

  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  double wall() const { return wall_offset_ + seconds(); }
  uint64_t steps() const { return log_.updates.empty() ? 0 : log_.updates.back().steps; }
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

  uint64_t goal_steps_, goal_iterations_;
  std::optional<double> threshold_;
  RunLog& log_;
  Clock::time_point start_;
  double wall_offset_ = 0;
  uint64_t first_steps_ = 0, first_iteration_ = 0;
  algos::ReturnWindow window_{100};
  bool reached_ = false;  // (a plain flag: GCC 12 warns falsely on an optional here)
  uint64_t steps_to_threshold_ = 0;
  double seconds_to_threshold_ = 0;
};

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream out;
  out.precision(10);
  out << v;
  return out.str();
}

std::string summary_json(const SessionResult& r, double wall) {
  std::ostringstream out;
  out.precision(10);
  out << "{\"kind\": \"lockstep summary\", \"algo\": \"" << r.algo << "\", \"env_id\": \""
      << r.env_id << "\", \"seed\": " << r.seed << ", \"threads\": " << r.threads
      << ", \"steps\": " << r.steps << ", \"episodes\": " << r.episodes
      << ", \"wall_seconds\": " << wall
      << ", \"steps_per_s\": " << json_number(static_cast<double>(r.steps) / wall)
      << ", \"final_mean_return\": " << (r.mean_return ? json_number(*r.mean_return) : "null")
      << ", \"steps_to_threshold\": ";
  if (r.steps_to_threshold)
    out << *r.steps_to_threshold << ", \"seconds_to_threshold\": " << r.seconds_to_threshold;
  else
    out << "null, \"seconds_to_threshold\": null";
  for (const auto& [name, value] : r.report.values)
    out << ", \"" << name << "\": " << json_number(value);
  out << ", \"digest\": \"" << r.param_digest << "\"}";
  return out.str();
}

// Where a session writes and what it continues from.
struct Start {
  fs::path dir;                        // where this session writes
  std::optional<OutputFolder> folder;  // a new run's (committed at the end)
  io::FolderLock lock;                 // a resumed run's
};

// Runs `trainer` (fresh or loaded from its checkpoint, its log in `log`)
// to the session's goal: checkpoints every `every` iterations and at the end,
// run.h5 rewritten with each, then summary.json.
SessionResult run(algos::Trainer& trainer, const RunInfo& info, RunLog& log, Start& start,
                  const SessionOptions& o, Reporter& reporter) {
  const std::vector<BufferView> state = trainer.state();  // the buffers never move
  std::set<std::string> names;  // checkpoints store each buffer by its name
  for (const BufferView& b : state)
    if (!names.insert(b.name).second)
      throw std::logic_error(info.algo + ": two state buffers are named " + b.name);
  const EnvSpec& spec = trainer.env_spec();
  const fs::path& dir = start.dir;
  // The log grows only by episodes during training.
  log.updates.reserve(trainer.planned_iterations());
  log.metrics.reserve(trainer.planned_iterations() * log.metric_names.size());
  const uint64_t every = o.checkpoint_every
                             ? o.checkpoint_every
                             : std::max<uint64_t>(1, trainer.planned_iterations() / 10);
  // Checkpoints are written by a background thread from a snapshot of the
  // state and the logs, so training waits only for the copy (and for the
  // previous write, if it is still going). One HDF5 user at a time.
  uint64_t checkpointed = trainer.iteration(), checkpoints = 0;
  double checkpoint_seconds = 0;  // training-thread time spent on checkpoints (logging only)
  std::thread writer;
  std::exception_ptr writer_error;
  auto wait_for_writer = [&] {
    if (writer.joinable()) writer.join();
    if (writer_error) std::rethrow_exception(std::exchange(writer_error, nullptr));
  };
  // One snapshot for the session, reused: the writer is done with it when the
  // next checkpoint starts, and copying into pages already mapped costs a
  // memcpy, not a page fault per 4 KiB (a 1M-row replay is 40+ MB).
  struct Snapshot {
    std::vector<std::vector<uint8_t>> bytes;
    std::vector<BufferView> views;
    RunLog log;
    uint64_t update = 0, steps = 0;
    RingSegment ring;  // ring buffers: the slots written since the previous checkpoint
  };
  auto snap = std::make_shared<Snapshot>();
  // Ring buffers (replay rows) are snapshot and stored from the slots written
  // since the last checkpoint (or the one resumed from) on: the rest are in
  // earlier segment files.
  uint64_t ring_from = 0;
  std::vector<RingShape> rings;  // for --keep-checkpoints: which segments a checkpoint needs
  for (const BufferView& b : state)
    if (b.ring_written) {
      ring_from = *b.ring_written;
      rings.push_back({b.name, b.part, dims_of(b)[0]});
    }
  Pruned pruned;  // written by the writer thread, read after it is joined
  auto checkpoint = [&] {
    const auto begin = Clock::now();
    wait_for_writer();
    if (snap->views.empty())
      for (const BufferView& b : state) {
        snap->bytes.emplace_back(b.count * dtype_size(b.dtype));
        BufferView copy = b;
        copy.data = snap->bytes.back().data();
        snap->views.push_back(copy);
      }
    for (size_t k = 0; k < state.size(); ++k) {
      const BufferView& b = state[k];
      if (!b.ring_written) {
        std::memcpy(snap->bytes[k].data(), b.data, snap->bytes[k].size());
        continue;
      }
      // Slots [from, to) in written order; at most one ring's worth.
      const uint64_t slots = dims_of(b)[0], to = *b.ring_written;
      const uint64_t from = std::max(ring_from, to - std::min(to, slots));
      const size_t slot_bytes = b.count / slots * dtype_size(b.dtype);
      for (uint64_t w = from; w < to; ++w)
        std::memcpy(&snap->bytes[k][(w - from) * slot_bytes],
                    static_cast<const uint8_t*>(b.data) + (w % slots) * slot_bytes, slot_bytes);
      BufferView& view = snap->views[k];
      view.count = b.count / slots * (to - from);
      view.shape = dims_of(b);
      view.shape[0] = to - from;
      snap->ring = {from, to};
    }
    for (const BufferView& b : state)
      if (b.ring_written) ring_from = *b.ring_written;
    snap->log = log;
    snap->update = trainer.iteration();
    snap->steps = trainer.steps();
    writer = std::thread([snap, &info, &dir, &writer_error, &o, &rings, &pruned] {
      try {
        const fs::path path = checkpoint_path(dir, snap->steps);
        // run.h5 first: it then always holds the logs of the newest checkpoint.
        write_run_file(dir / "run.h5", info, snap->log, path.filename().string());
        write_checkpoint(path, info, snap->views, snap->log, snap->update, snap->steps, snap->ring);
        // Only once the new checkpoint is in place do older ones go.
        const Pruned p =
            prune_checkpoints(dir, run_id(info), snap->steps, o.keep_checkpoints, rings);
        pruned.checkpoints += p.checkpoints;
        pruned.segments += p.segments;
        pruned.kept_foreign = p.kept_foreign;
      } catch (...) {
        writer_error = std::current_exception();
      }
    });
    checkpointed = trainer.iteration();
    ++checkpoints;
    checkpoint_seconds += std::chrono::duration<double>(Clock::now() - begin).count();
  };
  // The session's goal in steps, where iterations have a fixed number of
  // steps; training stops at the end of an iteration, so --until-step is
  // rounded up to one.
  const uint64_t per_iteration = trainer.steps_per_iteration();
  const uint64_t total_steps = trainer.planned_iterations() * per_iteration;
  uint64_t goal_steps = total_steps;
  if (per_iteration && o.until_step) {
    goal_steps =
        std::min(total_steps, (o.until_step + per_iteration - 1) / per_iteration * per_iteration);
    if (goal_steps != o.until_step)
      reporter.note("  --until-step " + std::to_string(o.until_step) +
                    " is rounded up to the end of an update: step " + std::to_string(goal_steps));
  } else if (o.until_step) {
    goal_steps = o.until_step;  // reached at the end of the iteration that passes it
  }
  Tracker tracker(goal_steps, trainer.planned_iterations(), spec.reward_threshold, log);
  const uint64_t start_steps = trainer.steps();
  stop_signal = 0;
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  try {
    while (trainer.more(o.until_step) && !stop_signal) {
      trainer.iterate();
      reporter.progress(tracker.on_iteration(trainer));
      if (trainer.iteration() % every == 0) checkpoint();
    }
  } catch (...) {
    if (writer.joinable()) writer.join();
    throw;
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  try {
    if (checkpointed != trainer.iteration()) checkpoint();
    wait_for_writer();
  } catch (...) {
    if (writer.joinable()) writer.join();
    throw;
  }
  if (start.folder) start.folder->commit();  // a replacement takes the old run's place

  SessionResult r;
  r.algo = info.algo;
  r.env_id = spec.id;
  r.seed = info.seed;
  r.threads = info.threads;
  r.run = o.run;
  r.stopped_by = static_cast<int>(stop_signal);
  r.iteration = trainer.iteration();
  r.steps = trainer.steps();
  r.session_steps = r.steps - start_steps;
  r.episodes = trainer.episodes_done();
  r.session_seconds = tracker.seconds();
  r.checkpoints = checkpoints;
  r.checkpoint_every = every;
  r.checkpoint_seconds = checkpoint_seconds;
  r.pruned = pruned;
  r.window = tracker.window().count();
  if (r.window) r.mean_return = tracker.window().mean();
  r.reward_threshold = spec.reward_threshold;
  r.steps_to_threshold = tracker.steps_to_threshold();
  r.seconds_to_threshold = tracker.seconds_to_threshold();
  r.param_digest = trainer.param_digest().hex();
  if (r.stopped_by) return r;  // no summary: the run goes on later
  r.report = trainer.report();
  r.summary_json = summary_json(r, tracker.wall());
  io::write_file_atomic(o.run / "summary.json", r.summary_json + "\n");
  if (!o.json_summary.empty()) io::write_file_atomic(o.json_summary, r.summary_json + "\n");
  return r;
}

std::string describe_budget(algos::Trainer& trainer) {
  if (trainer.steps_per_iteration() == 0)
    return std::to_string(trainer.planned_iterations()) + " iterations";
  return std::to_string(trainer.steps_per_iteration()) + " steps per update, " +
         std::to_string(trainer.planned_iterations() * trainer.steps_per_iteration()) + " steps";
}

bool has_checkpoint(const fs::path& run) {
  std::error_code error;
  for (const auto& e : fs::directory_iterator(run / "checkpoints", error))
    if (checkpoint_steps(e.path().filename().string())) return true;
  return false;
}

}  // namespace

SessionResult train(const std::string& algo, algos::AlgorithmConfig& config,
                    const io::Config& source, const SessionOptions& o, Reporter& reporter) {
  const std::string text = resolved_config_text(algo, config);
  ThreadPool pool(o.threads);
  const std::unique_ptr<algos::Trainer> trainer = make_trainer(config, source, pool);
  RunLog log;
  log.metric_names = trainer->metric_names();
  const RunInfo info{algo, text, config.seed(), pool.threads()};
  // The folder is claimed only now, with the config valid and the algorithm
  // built; with --force the run is written beside the old one.
  Start start;
  start.folder.emplace(o.run, o.force, true, require_lockstep_run);
  start.dir = start.folder->path();
  fs::create_directories(start.dir / "checkpoints");
  io::write_file_atomic(start.dir / "config.toml", text);
  write_run_file(start.dir / "run.h5", info, log, "");  // a lockstep run from here on
  reporter.note("training " + algo + " on " + trainer->env_spec().id + ": " +
                describe_budget(*trainer) + ", " + std::to_string(pool.threads()) + " threads");
  if (start.folder->replacing())
    reporter.note("  writing in " + start.dir.string() + "; it replaces " + o.run.string() +
                  " when the run ends");
  return run(*trainer, info, log, start, o, reporter);
}

SessionResult resume(const std::string& from, const SessionOptions& o, Reporter& reporter) {
  if (!o.json_summary.empty()) check_outputs(std::nullopt, false, o.json_summary);
  StoredRun stored = open_run(o.run);
  std::string checkpoint;
  {
    const io::H5Reader file((o.run / "run.h5").string());
    require_this_isa(file, "resume");
    if (!from.empty() || has_checkpoint(o.run))
      checkpoint = find_checkpoint(o.run, from).string();
    else if (file.attribute("updates") != "0")
      throw InputError(file.path() + ": records " + file.attribute("updates") +
                       " updates, but no checkpoint is left in " +
                       (o.run / "checkpoints").string());
  }
  ThreadPool pool(o.threads);
  const std::unique_ptr<algos::Trainer> trainer =
      make_trainer(*stored.algorithm, stored.config, pool);
  RunLog log;
  log.metric_names = trainer->metric_names();
  const RunInfo info{stored.algo, stored.config_text, stored.algorithm->seed(), pool.threads()};
  Start start;
  start.dir = o.run;
  start.lock = io::FolderLock(o.run);
  remove_stale_temporaries(o.run);
  if (!checkpoint.empty()) {
    load_checkpoint(o.run, checkpoint, trainer->state(), StateScope::Whole, &log);
    if (log.updates.size() != trainer->iteration() || log.metric_names != trainer->metric_names() ||
        (!log.updates.empty() && !(log.updates.back().digest == trainer->digest())))
      throw InputError(checkpoint + ": its state does not match its log (update " +
                       std::to_string(trainer->iteration()) + ")" +
                       previous_checkpoint_hint(o.run, checkpoint));
  }
  reporter.note("resuming " + stored.algo + " on " + trainer->env_spec().id + " from " +
                (checkpoint.empty() ? "the start (no checkpoint yet)" : checkpoint) + " (update " +
                std::to_string(trainer->iteration()) + ", step " +
                std::to_string(trainer->steps()) + "), " + std::to_string(pool.threads()) +
                " threads");
  return run(*trainer, info, log, start, o, reporter);
}

}  // namespace lockstep::runner
