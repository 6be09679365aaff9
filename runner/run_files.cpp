#include "runner/run_files.h"

#include <cstring>

#include <algorithm>
#include <charconv>
#include <set>

#include "engine/build_info.h"
#include "engine/error.h"

namespace lockstep::runner {
namespace fs = std::filesystem;
namespace {

void write_info(io::H5Writer& out, const RunInfo& info, const std::string& kind) {
  out.attribute("kind", kind);
  out.attribute("lockstep_version", build_info::kVersion);
  out.attribute("git_commit", build_info::kGitCommit);
  out.attribute("compiler", build_info::kCompiler);
  out.attribute("isa", build_info::kIsa);
  out.attribute("fp_flags", build_info::kFpFlags);
  out.attribute("algo", info.algo);
  out.attribute("config", info.config_text);
  out.attribute("", "seed", static_cast<int64_t>(info.seed));
  out.attribute("", "threads", static_cast<int64_t>(info.threads));
  out.attribute("run_id", run_id(info));
}

// Columns of a log, as extendible 1-D datasets (pandas: DataFrame({k: f[g][k][:]})).
template <class Row, class Field>
std::vector<Field> column(const std::vector<Row>& rows, Field Row::*field) {
  std::vector<Field> out;
  out.reserve(rows.size());
  for (const Row& r : rows) out.push_back(r.*field);
  return out;
}
template <class T>
void put(io::H5Writer& out, const std::string& path, const std::vector<T>& values) {
  out.write_array(path, dtype_of<T>(), values.data(), {values.size()}, true);
}

void write_logs(io::H5Writer& out, const RunLog& log) {
  using algos::EpisodeRecord;
  const auto& e = log.episodes;
  put(out, "episodes/step", column(e, &EpisodeRecord::step));
  put(out, "episodes/instance", column(e, &EpisodeRecord::instance));
  put(out, "episodes/return", column(e, &EpisodeRecord::episode_return));
  put(out, "episodes/length", column(e, &EpisodeRecord::length));
  std::vector<uint8_t> terminated;
  for (const auto& r : e) terminated.push_back(r.terminated ? 1 : 0);
  put(out, "episodes/terminated", terminated);
  const auto& u = log.updates;
  put(out, "updates/update", column(u, &LogRow::update));
  put(out, "updates/step", column(u, &LogRow::steps));
  // The algorithm's named metrics, one column each; their order (which the log
  // digest follows) is the group's attribute "metrics".
  std::string names;
  for (size_t m = 0; m < log.metric_names.size(); ++m) {
    std::vector<double> values(u.size());
    for (size_t k = 0; k < u.size(); ++k) values[k] = log.metrics_of(k)[m];
    put(out, "updates/" + log.metric_names[m], values);
    names += (m ? "," : "") + log.metric_names[m];
  }
  out.attribute("updates", "metrics", names);
  // Logging only (no digest covers it): seconds since the run started, over
  // all its sessions, so totals survive a resume.
  put(out, "updates/wall_seconds", column(u, &LogRow::wall_seconds));
  // The digest chain: one XXH3-128 (high, low) per update, whole and by part.
  const std::pair<const char*, Digest128 algos::StateDigest::*> parts[] = {
      {"total", &algos::StateDigest::total},
      {"parameters", &algos::StateDigest::parameters},
      {"optimizer", &algos::StateDigest::optimizer},
      {"environment", &algos::StateDigest::environment},
      {"rng", &algos::StateDigest::rng}};
  for (const auto& [name, part] : parts) {
    std::vector<uint64_t> words;
    for (const auto& r : u) {
      words.push_back((r.digest.*part).high);
      words.push_back((r.digest.*part).low);
    }
    out.write_array(std::string("digests/") + name, Dtype::UInt64, words.data(), {u.size(), 2},
                    true);
  }
  std::vector<uint64_t> words;
  for (const Digest128& d : log_chain(log)) {
    words.push_back(d.high);
    words.push_back(d.low);
  }
  out.write_array("digests/log", Dtype::UInt64, words.data(), {u.size(), 2}, true);
}

// The updates' episodes: those that ended by each update's step, in log order.
template <class Fn>
void for_each_update(const RunLog& log, Fn&& fn) {
  size_t first = 0;
  for (size_t k = 0; k < log.updates.size(); ++k) {
    const LogRow& u = log.updates[k];
    size_t last = first;
    while (last < log.episodes.size() && log.episodes[last].step <= u.steps) ++last;
    fn(u, log.metrics_of(k),
       std::span<const algos::EpisodeRecord>(log.episodes.data() + first, last - first));
    first = last;
  }
}

std::string part_name(StatePart part) {
  switch (part) {
    case StatePart::Parameters:
      return "parameters";
    case StatePart::Optimizer:
      return "optimizer";
    case StatePart::Environment:
      return "environment";
    case StatePart::Rng:
      return "rng";
    case StatePart::Replay:
      return "replay";
  }
  return "unknown";
}

}  // namespace

std::optional<uint64_t> checkpoint_steps(const std::string& file) {
  if (file.size() <= 8 || file.rfind("step_", 0) != 0 || !file.ends_with(".h5")) return {};
  uint64_t steps = 0;
  const char* first = file.data() + 5;
  const char* last = file.data() + file.size() - 3;
  const auto [end, error] = std::from_chars(first, last, steps);
  if (error != std::errc() || end != last || *first == '+') return {};
  return steps;
}

std::string run_id(const RunInfo& info) {
  Hasher h;
  const std::string text = "lockstep run\n" + info.algo + "\n" + info.config_text;
  h.update(text.data(), text.size());
  return h.finish().hex();
}

Digest128 log_digest(const Digest128& previous, uint64_t update, uint64_t steps,
                     std::span<const double> metrics,
                     std::span<const algos::EpisodeRecord> episodes) {
  Hasher h;
  auto add = [&](const auto& value) { h.update(&value, sizeof value); };
  add(previous.high);
  add(previous.low);
  // The logged fields one by one (no padding bytes); wall time is not a result.
  add(update);
  add(steps);
  for (const double v : metrics) add(v);
  for (const auto& e : episodes) {
    add(e.step);
    add(e.instance);
    add(e.length);
    add(e.episode_return);
    const uint8_t terminated = e.terminated ? 1 : 0;
    add(terminated);
  }
  return h.finish();
}

std::vector<Digest128> log_chain(const RunLog& log) {
  std::vector<Digest128> chain;
  chain.reserve(log.updates.size());
  Digest128 previous;
  for_each_update(log, [&](const LogRow& u, std::span<const double> metrics,
                           std::span<const algos::EpisodeRecord> e) {
    previous = log_digest(previous, u.update, u.steps, metrics, e);
    chain.push_back(previous);
  });
  return chain;
}

fs::path ring_segment_path(const fs::path& run, uint64_t from, uint64_t to) {
  return run / "checkpoints" /
         ("replay_rows_" + std::to_string(from) + "_" + std::to_string(to) + ".h5");
}

std::optional<RingSegment> ring_segment_range(const std::string& name) {
  const std::string prefix = "replay_rows_", suffix = ".h5";
  if (name.size() <= prefix.size() + suffix.size() || name.rfind(prefix, 0) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return std::nullopt;
  const std::string middle =
      name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  const size_t cut = middle.find('_');
  if (cut == std::string::npos || cut == 0 || cut + 1 == middle.size() ||
      middle.find_first_not_of("0123456789_") != std::string::npos ||
      middle.find('_', cut + 1) != std::string::npos || middle.size() > 41)
    return std::nullopt;
  RingSegment r{std::stoull(middle.substr(0, cut)), std::stoull(middle.substr(cut + 1))};
  if (r.from >= r.to) return std::nullopt;
  return r;
}

void write_checkpoint(const fs::path& path, const RunInfo& info,
                      const std::vector<BufferView>& state, const RunLog& log, uint64_t update,
                      uint64_t steps, const RingSegment& ring) {
  std::vector<BufferView> whole, rows;
  for (const BufferView& b : state) (b.ring_written ? rows : whole).push_back(b);
  if (!rows.empty() && ring.to > ring.from) {
    // The segment first: a checkpoint never names rows that are not on disk.
    io::H5Writer segment(
        ring_segment_path(path.parent_path().parent_path(), ring.from, ring.to).string(), true,
        true);
    write_info(segment, info, "lockstep replay rows");
    segment.attribute("", "from", static_cast<int64_t>(ring.from));
    segment.attribute("", "to", static_cast<int64_t>(ring.to));
    segment.write("rows", rows);
    segment.commit();
  }
  io::H5Writer out(path.string(), true, true);
  write_info(out, info, "lockstep checkpoint");
  out.attribute("", "update", static_cast<int64_t>(update));
  out.attribute("", "steps", static_cast<int64_t>(steps));
  out.write("state", whole);
  for (const BufferView& b : whole) out.attribute("state/" + b.name, "part", part_name(b.part));
  for (const BufferView& b : rows) {
    std::vector<uint64_t> written = {ring.to};
    out.write("rings", view_of(b.name, written, b.part));
  }
  // The logs live in run.h5 (written first, so it always reaches the newest
  // checkpoint); the checkpoint records how far they go and their digest.
  out.attribute("", "log_episodes", static_cast<int64_t>(log.episodes.size()));
  out.attribute("", "log_updates", static_cast<int64_t>(log.updates.size()));
  const std::vector<Digest128> chain = log_chain(log);
  out.attribute("log_digest", chain.empty() ? Digest128{}.hex() : chain.back().hex());
  out.commit();
}

void require_this_isa(const io::H5Reader& run_file, const std::string& action) {
  if (!run_file.has_attribute("", "isa")) return;
  const std::string isa = run_file.attribute("isa");
  if (isa == build_info::kIsa) return;
  throw InputError(run_file.path() + ": trained by an " + isa + " build, and this is an " +
                   build_info::kIsa + " build; training bits differ between ISA levels (" +
                   (action == "resume" ? "a run continued on another level could be verified "
                                         "by no build"
                                       : "the runs would diverge by design") +
                   "), so " + action + " it with an " + isa +
                   " build (cmake -DLOCKSTEP_ISA=" + isa + ")");
}

void write_run_file(const fs::path& path, const RunInfo& info, const RunLog& log,
                    const std::string& last_checkpoint) {
  io::H5Writer out(path.string(), true, true);
  write_info(out, info, "lockstep run");
  out.attribute("", "updates", static_cast<int64_t>(log.updates.size()));
  out.attribute("", "steps",
                static_cast<int64_t>(log.updates.empty() ? 0 : log.updates.back().steps));
  out.attribute("last_checkpoint", last_checkpoint);
  write_logs(out, log);
  out.commit();
}

std::string file_kind(const io::H5Reader& file) {
  const std::string kind = file.has_attribute("", "kind") ? file.attribute("kind") : "";
  if (kind != "lockstep run" && kind != "lockstep checkpoint")
    throw InputError(file.path() + ": not a lockstep run or checkpoint file");
  return kind;
}

RunLog read_log(const io::H5Reader& f) {
  RunLog log;
  const auto step = f.read_all<uint64_t>("episodes/step");
  const auto instance = f.read_all<uint32_t>("episodes/instance");
  const auto ret = f.read_all<double>("episodes/return");
  const auto length = f.read_all<int32_t>("episodes/length");
  const auto terminated = f.read_all<uint8_t>("episodes/terminated");
  if (instance.size() != step.size() || ret.size() != step.size() || length.size() != step.size() ||
      terminated.size() != step.size())
    throw InputError(f.path() + ": the episode log's columns differ in length");
  for (size_t k = 0; k < step.size(); ++k)
    log.episodes.push_back({step[k], instance[k], length[k], ret[k], terminated[k] != 0});
  const auto update = f.read_all<uint64_t>("updates/update");
  const auto steps = f.read_all<uint64_t>("updates/step");
  const size_t n = update.size();
  const auto wall = f.has("updates/wall_seconds") ? f.read_all<double>("updates/wall_seconds")
                                                  : std::vector<double>(n, 0.0);
  // The metric names in their order (files before named metrics: PPO's seven).
  std::string names = "lr,policy_loss,value_loss,entropy,approx_kl,clip_fraction,grad_norm";
  if (f.has_attribute("updates", "metrics")) names = f.attribute("updates", "metrics");
  for (size_t start = 0; !names.empty() && start <= names.size();) {
    const size_t comma = std::min(names.find(',', start), names.size());
    log.metric_names.push_back(names.substr(start, comma - start));
    start = comma + 1;
  }
  std::vector<std::vector<double>> columns;
  for (const std::string& name : log.metric_names) {
    columns.push_back(f.read_all<double>("updates/" + name));
    if (columns.back().size() != n)
      throw InputError(f.path() + ": the update log's columns differ in length (updates/" + name +
                       ")");
  }
  std::vector<uint64_t> digests[5];
  const char* parts_names[5] = {"total", "parameters", "optimizer", "environment", "rng"};
  for (int p = 0; p < 5; ++p)
    digests[p] = f.read_all<uint64_t>(std::string("digests/") + parts_names[p]);
  if (steps.size() != n || wall.size() != n)
    throw InputError(f.path() + ": the update log's columns differ in length");
  for (int p = 0; p < 5; ++p)
    if (digests[p].size() != 2 * n)
      throw InputError(f.path() + ": the digest chain has " +
                       std::to_string(digests[p].size() / 2) + " entries for " + std::to_string(n) +
                       " updates");
  log.metrics.reserve(n * columns.size());
  for (size_t k = 0; k < n; ++k) {
    LogRow u;
    u.update = update[k];
    u.steps = steps[k];
    u.wall_seconds = wall[k];
    Digest128* parts[5] = {&u.digest.total, &u.digest.parameters, &u.digest.optimizer,
                           &u.digest.environment, &u.digest.rng};
    for (int p = 0; p < 5; ++p) *parts[p] = {digests[p][2 * k], digests[p][2 * k + 1]};
    log.updates.push_back(u);
    for (const auto& column : columns) log.metrics.push_back(column[k]);
  }
  const auto stored = f.read_all<uint64_t>("digests/log");
  if (stored.size() != 2 * n)
    throw InputError(f.path() + ": the log's digest chain has " +
                     std::to_string(stored.size() / 2) + " entries for " + std::to_string(n) +
                     " updates");
  const std::vector<Digest128> chain = log_chain(log);
  for (size_t k = 0; k < n; ++k)
    if (!(chain[k] == Digest128{stored[2 * k], stored[2 * k + 1]}))
      throw InputError(f.path() + ": the log of update " + std::to_string(k + 1) +
                       " does not match its digest (digests/log)");
  return log;
}

namespace {

// A ring buffer's last min(written, slots) slots, from the run's segments.
void load_ring(const fs::path& run, const io::H5Reader& checkpoint, const std::string& run_id,
               const BufferView& b) {
  std::vector<uint64_t> written(1);
  checkpoint.read("rings", {view_of(b.name, written, b.part)});
  if (*b.ring_written != written[0])
    throw InputError(checkpoint.path() + ": 'rings/" + b.name + "' says " +
                     std::to_string(written[0]) + " slots were written, the state says " +
                     std::to_string(*b.ring_written));
  const std::vector<uint64_t> dims = dims_of(b);
  const uint64_t slots = dims[0];
  const size_t slot_bytes = b.count / slots * dtype_size(b.dtype);
  std::memset(b.data, 0, b.count * dtype_size(b.dtype));  // unfilled slots hold zeros
  std::vector<RingSegment> segments;
  std::error_code error;
  for (const auto& e : fs::directory_iterator(run / "checkpoints", error))
    if (const auto r = ring_segment_range(e.path().filename().string())) segments.push_back(*r);
  uint64_t at = written[0] - std::min(written[0], slots);
  while (at < written[0]) {
    // The segment holding slot `at` that reaches furthest (any will do: a
    // resumed run rewrites the same rows).
    const RingSegment* best = nullptr;
    for (const RingSegment& r : segments)
      if (r.from <= at && at < r.to && (!best || r.to > best->to)) best = &r;
    if (!best)
      throw InputError(checkpoint.path() + ": needs replay rows from slot " + std::to_string(at) +
                       " on, which no " + (run / "checkpoints").string() +
                       "/replay_rows_*.h5 file holds");
    const io::H5Reader segment(ring_segment_path(run, best->from, best->to).string());
    if (!segment.has_attribute("", "run_id") || segment.attribute("run_id") != run_id)
      throw InputError(segment.path() + ": replay rows of another run");
    std::vector<uint64_t> shape = dims;
    shape[0] = best->to - best->from;
    std::vector<uint8_t> bytes(shape[0] * slot_bytes);
    BufferView rows = b;
    rows.data = bytes.data();
    rows.count = b.count / slots * shape[0];
    rows.shape = shape;
    segment.read("rows", {rows});
    const uint64_t end = std::min(best->to, written[0]);
    for (; at < end; ++at)
      std::memcpy(static_cast<uint8_t*>(b.data) + (at % slots) * slot_bytes,
                  &bytes[(at - best->from) * slot_bytes], slot_bytes);
  }
}

// A checkpoint whose state lists other buffers than this build's trainer
// (one written by a lockstep that kept more or less state) is refused by
// name, before its bits are compared with the log (which would fail too,
// but as if the file were damaged). Every checkpoint of the run is alike, so
// the error suggests no other one.
struct StateLayoutError : InputError {
  using InputError::InputError;
};

void require_state_names(const io::H5Reader& checkpoint, const std::string& group,
                         const std::vector<BufferView>& state, StateScope scope) {
  std::set<std::string> expected, found;
  for (const BufferView& b : state) expected.insert(b.name);
  const std::string prefix = group + "/";
  for (const io::H5Reader::Member& m : checkpoint.tree())
    if (m.kind == "dataset" && m.path.rfind(prefix, 0) == 0)
      found.insert(m.path.substr(prefix.size()));
  const auto first_absent = [](const std::set<std::string>& from, const std::set<std::string>& in) {
    for (const std::string& name : from)
      if (!in.contains(name)) return name;
    return std::string();
  };
  const std::string extra = scope == StateScope::Whole ? first_absent(found, expected) : "";
  const std::string missing = first_absent(expected, found);
  if (extra.empty() && missing.empty()) return;
  const std::string commit = checkpoint.has_attribute("", "git_commit")
                                 ? checkpoint.attribute("git_commit")
                                 : std::string("unknown");
  throw StateLayoutError(
      checkpoint.path() + ": its state " +
      (extra.empty() ? "lacks '" + prefix + missing + "', which this build's trainer needs"
                     : "holds '" + prefix + extra + "', which this build's trainer does not keep") +
      ": written by lockstep commit " + commit + ", this is " + build_info::kGitCommit +
      "; resume or verify it with the build that wrote it");
}

}  // namespace

void load_checkpoint(const fs::path& run, const fs::path& path,
                     const std::vector<BufferView>& state, StateScope scope, RunLog* log) {
  const io::H5Reader run_file((run / "run.h5").string());
  if (file_kind(run_file) != "lockstep run") throw InputError(run_file.path() + ": not a run file");
  try {
    const io::H5Reader checkpoint(path.string());
    if (file_kind(checkpoint) != "lockstep checkpoint")
      throw InputError(checkpoint.path() + ": not a checkpoint");
    if (!checkpoint.has_attribute("", "run_id") || !run_file.has_attribute("", "run_id"))
      throw InputError(checkpoint.path() + ": has no run identity (written by an older lockstep)");
    if (checkpoint.attribute("run_id") != run_file.attribute("run_id"))
      throw InputError(checkpoint.path() + ": a checkpoint of another run (another config or " +
                       "seed: run id " + checkpoint.attribute("run_id") + ", " + run_file.path() +
                       " has " + run_file.attribute("run_id") + ")");
    std::vector<BufferView> whole, rings;
    for (const BufferView& b : state) (b.ring_written ? rings : whole).push_back(b);
    require_state_names(checkpoint, "state", whole, scope);
    require_state_names(checkpoint, "rings", rings, scope);
    checkpoint.read("state", whole);
    for (const BufferView& b : rings) load_ring(run, checkpoint, run_file.attribute("run_id"), b);
    if (log) {
      // The log up to the checkpoint: run.h5's, cut at the checkpoint's lengths,
      // whose digest chain must end in the checkpoint's log digest.
      *log = read_log(run_file);
      const auto episodes = std::stoull(checkpoint.attribute("log_episodes"));
      const auto updates = std::stoull(checkpoint.attribute("log_updates"));
      if (episodes > log->episodes.size() || updates > log->updates.size())
        throw InputError(run_file.path() + ": its log ends before " + checkpoint.path());
      log->episodes.resize(episodes);
      log->updates.resize(updates);
      log->metrics.resize(updates * log->metric_names.size());
      const std::vector<Digest128> chain = log_chain(*log);
      const std::string digest = chain.empty() ? Digest128{}.hex() : chain.back().hex();
      if (digest != checkpoint.attribute("log_digest"))
        throw InputError(run_file.path() + ": its log up to " + checkpoint.path() +
                         " does not match the checkpoint's log digest");
    }
  } catch (const StateLayoutError&) {
    throw;
  } catch (const InputError& e) {
    throw InputError(e.what() + previous_checkpoint_hint(run, path));
  }
}

std::string previous_checkpoint_hint(const fs::path& run, const fs::path& checkpoint) {
  const uint64_t steps = checkpoint_steps(checkpoint.filename().string()).value_or(UINT64_MAX);
  std::optional<uint64_t> previous;
  std::error_code error;
  for (const auto& e : fs::directory_iterator(run / "checkpoints", error)) {
    const auto s = checkpoint_steps(e.path().filename().string());
    if (s && *s < steps && (!previous || *s > *previous)) previous = s;
  }
  if (!previous) return "; there is no earlier checkpoint";
  const std::string earlier = "step_" + std::to_string(*previous);
  return "; the previous checkpoint is " + earlier + " (--from " + earlier + ")";
}

namespace {

// A file this run's lockstep wrote: a regular file (a link is never
// lockstep's) whose seal holds, of `kind`, with this run's run_id.
bool written_for_run(const fs::path& file, const std::string& kind, const std::string& run_id) {
  std::error_code error;
  if (!fs::is_regular_file(fs::symlink_status(file, error))) return false;
  try {
    const io::H5Reader f(file.string());
    return f.has_attribute("", "kind") && f.attribute("kind") == kind &&
           f.has_attribute("", "run_id") && f.attribute("run_id") == run_id;
  } catch (const InputError&) {
    return false;
  }
}

// The first ring slot a checkpoint needs: min over its rings of
// written - min(written, slots); nothing when it cannot be read.
std::optional<uint64_t> first_needed_slot(const fs::path& checkpoint,
                                          const std::vector<RingShape>& rings) {
  try {
    const io::H5Reader f(checkpoint.string());
    uint64_t first = UINT64_MAX;
    for (const RingShape& ring : rings) {
      std::vector<uint64_t> written(1);
      f.read("rings", {view_of(ring.name, written, ring.part)});
      first = std::min(first, written[0] - std::min(written[0], ring.slots));
    }
    return first;
  } catch (const InputError&) {
    return std::nullopt;
  }
}

}  // namespace

Pruned prune_checkpoints(const fs::path& run, const std::string& run_id, uint64_t newest,
                         size_t keep, const std::vector<RingShape>& rings) {
  Pruned pruned;
  if (keep == 0) return pruned;
  const fs::path folder = run / "checkpoints";
  std::vector<std::pair<uint64_t, fs::path>> older;  // (steps, path), up to `newest`
  std::vector<std::pair<RingSegment, fs::path>> segments;
  std::error_code error;
  for (const auto& e : fs::directory_iterator(folder, error)) {
    const std::string name = e.path().filename().string();
    if (const auto steps = checkpoint_steps(name); steps && *steps <= newest)
      older.emplace_back(*steps, e.path());
    else if (const auto range = ring_segment_range(name))
      segments.emplace_back(*range, e.path());
  }
  std::sort(older.begin(), older.end(),
            [](const auto& a, const auto& b) { return a.first > b.first; });
  // The `keep` newest of this run's stay (a file not provably its own neither
  // counts nor goes); the oldest of this run's left decides which replay rows
  // are still needed.
  std::optional<fs::path> oldest_left;
  size_t kept = 0;
  for (const auto& [steps, path] : older) {
    if (!written_for_run(path, "lockstep checkpoint", run_id)) {
      ++pruned.kept_foreign;
      continue;
    }
    if (kept < keep || !fs::remove(path, error)) {
      ++kept;
      oldest_left = path;
      continue;
    }
    ++pruned.checkpoints;
  }
  if (rings.empty() || !oldest_left) return pruned;
  const std::optional<uint64_t> first = first_needed_slot(*oldest_left, rings);
  if (!first) return pruned;  // unreadable: keep every segment
  for (const auto& [range, path] : segments)
    if (range.to <= *first) {
      if (!written_for_run(path, "lockstep replay rows", run_id))
        ++pruned.kept_foreign;
      else if (fs::remove(path, error))
        ++pruned.segments;
    }
  return pruned;
}

fs::path checkpoint_path(const fs::path& run, uint64_t steps) {
  return run / "checkpoints" / ("step_" + std::to_string(steps) + ".h5");
}

fs::path find_checkpoint(const fs::path& run, const std::string& name) {
  if (!fs::is_directory(run)) throw InputError(run.string() + ": no such run folder");
  if (!name.empty()) {
    fs::path p = name.find('/') != std::string::npos ? fs::path(name) : run / "checkpoints" / name;
    if (p.extension() != ".h5") p += ".h5";
    if (!fs::exists(p)) throw InputError(p.string() + ": no such checkpoint");
    return p;
  }
  std::optional<fs::path> newest;
  uint64_t newest_steps = 0;
  if (fs::is_directory(run / "checkpoints"))
    for (const auto& entry : fs::directory_iterator(run / "checkpoints")) {
      const auto steps = checkpoint_steps(entry.path().filename().string());
      if (steps && (!newest || *steps > newest_steps)) {
        newest = entry.path();
        newest_steps = *steps;
      }
    }
  if (!newest)
    throw InputError(run.string() + ": no checkpoint in " + (run / "checkpoints").string());
  return *newest;
}

}  // namespace lockstep::runner
