#include "runner/export.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <exception>
#include <filesystem>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include "algos/algorithm.h"
#include "engine/error.h"
#include "engine/rng.h"
#include "envs/registry.h"
#include "io/config.h"
#include "io/hdf5.h"
#include "io/json.h"
#include "io/paths.h"
#include "runner/run_files.h"
#include "runner/run_folder.h"
#include "runner/session.h"

namespace lockstep::runner {
namespace fs = std::filesystem;

const char* const kReplaySelectionRule =
    "the episodes whose first and last rows the replay buffer still holds, in the order they "
    "started (slot, then instance); --episodes E or --steps S: the first ones of that order";

const char* const kEpisodeSelectionRule =
    "episodes are numbered in the order they start (vector step, then instance) and the dataset "
    "holds the first ones of that order (--episodes E: the first E; --steps S: the shortest such "
    "prefix with at least S steps), each written once it and every episode before it have ended";

namespace {

// --- One episode ------------------------------------------------------------------------------

// Where each field sits in a row of an episode's record. Row t holds
// observation t and the state at it, then action t, reward t and its two
// flags; the last row (observation T) only the first two. One interleaved
// row keeps a step's stores to an instance in one or two cache lines: with a
// thousand instances stepped together, an array per field would not stay in cache.
struct RowLayout {
  size_t obs_dim = 0, components = 0, action_dim = 0;
  bool discrete = true;
  size_t state = 0, action = 0, reward = 0, flags = 0, bytes = 0;  // byte offsets, row size

  RowLayout() = default;
  RowLayout(size_t d, size_t state_components, size_t ad, bool is_discrete)
      : obs_dim(d), components(state_components), action_dim(ad), discrete(is_discrete) {
    const auto align8 = [](size_t x) { return (x + 7) / 8 * 8; };
    state = align8(d * sizeof(float));
    action = state + components * sizeof(double);
    reward = align8(action + (discrete ? sizeof(int64_t) : ad * sizeof(float)));
    flags = reward + sizeof(double);
    bytes = align8(flags + 2);
  }
};

// An episode being collected, or ended and waiting for the episodes that
// started before it. Its rows keep their capacity when it is reused.
struct EpisodeRows {
  uint64_t rank = 0;              // its place in the start order (the selection rule)
  uint32_t instance = 0;          // the instance that played it
  uint64_t instance_episode = 0;  // episodes that instance began before it
  uint64_t reset_counter = 0;     // the instance's reset stream's word counter at its reset
  uint64_t replay_slot = 0;       // from a replay: its first row's place among the stored slots
  std::vector<uint8_t> bytes;     // room for rows of RowLayout::bytes (grown by doubling)
  size_t rows = 0;                // observations recorded (T + 1 once ended)
  double logged_return = 0;       // the environment's own episode return
  bool ended = false;
  uint64_t steps() const { return rows - 1; }  // once ended

  const uint8_t* row(size_t t, const RowLayout& l) const { return bytes.data() + t * l.bytes; }
  // Row t, made room for.
  uint8_t* open_row(size_t t, const RowLayout& l) {
    if ((t + 1) * l.bytes > bytes.size())
      bytes.resize(std::max<size_t>(2 * bytes.size(), 32 * l.bytes));
    return bytes.data() + t * l.bytes;
  }
};

// `count` floats from row bytes, or into them (a loop: a memcpy call per
// short row costs more than the copy).
inline void copy_floats(float* to, const uint8_t* from, size_t count) {
  for (size_t k = 0; k < count; ++k) std::memcpy(to + k, from + k * sizeof(float), sizeof(float));
}
inline void copy_floats(uint8_t* to, const float* from, size_t count) {
  for (size_t k = 0; k < count; ++k) std::memcpy(to + k * sizeof(float), from + k, sizeof(float));
}

// Field values of rows [first, first + count) of an episode, appended to `to`
// (`width` values of T at byte `offset` of each row).
template <class T>
void append_field(const EpisodeRows& e, const RowLayout& l, size_t offset, size_t width,
                  size_t first, size_t count, std::vector<T>& to) {
  const size_t at = to.size();
  to.resize(at + count * width);
  T* out = to.data() + at;
  for (size_t t = 0; t < count; ++t) {
    const uint8_t* from = e.row(first + t, l) + offset;
    for (size_t k = 0; k < width; ++k) std::memcpy(out++, from + k * sizeof(T), sizeof(T));
  }
}

// NumPy's sum of a contiguous float64 array (pairwise, eight accumulators in
// blocks of up to 128), so the reward statistics are the bits numpy gives.
double numpy_sum(const double* x, size_t n) {
  if (n < 8) {
    double s = 0.0;  // numpy starts from -0.0 only for empty arrays' identity; 0.0 + x is x
    for (size_t k = 0; k < n; ++k) s += x[k];
    return n == 0 ? 0.0 : s;
  }
  if (n <= 128) {
    double r[8];
    for (size_t j = 0; j < 8; ++j) r[j] = x[j];
    size_t k = 8;
    for (; k + 8 <= n; k += 8)
      for (size_t j = 0; j < 8; ++j) r[j] += x[k + j];
    double s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; k < n; ++k) s += x[k];
    return s;
  }
  size_t half = n / 2;
  half -= half % 8;
  return numpy_sum(x, half) + numpy_sum(x + half, n - half);
}

// Minari's EpisodeMetadataCallback: rewards' sum, mean, std (ddof 0), max, min.
struct RewardStats {
  double sum, mean, std, max, min;
};
RewardStats reward_stats(const std::vector<double>& rewards, std::vector<double>& scratch) {
  const size_t n = rewards.size();
  RewardStats s{};
  s.sum = numpy_sum(rewards.data(), n);
  s.mean = s.sum / static_cast<double>(n);
  scratch.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const double deviation = rewards[k] - s.mean;
    scratch[k] = deviation * deviation;
  }
  s.std = std::sqrt(numpy_sum(scratch.data(), n) / static_cast<double>(n));
  s.max = *std::max_element(rewards.begin(), rewards.end());
  s.min = *std::min_element(rewards.begin(), rewards.end());
  return s;
}

// Numbers as Python's repr (Minari's metadata): infinite bounds as Infinity.
std::string number(double v) {
  return io::json_number(v, true);
}

// Minari's serialize_space: a JSON object, stored in metadata.json as a string.
std::string space_json(const Space& space) {
  std::ostringstream out;
  if (space.is_discrete()) {
    out << "{\"type\": \"Discrete\", \"dtype\": \"int64\", \"start\": 0, \"n\": " << space.n << "}";
    return out.str();
  }
  out << "{\"type\": \"Box\", \"dtype\": \"" << dtype_name(space.dtype) << "\", \"shape\": [";
  for (size_t k = 0; k < space.shape.size(); ++k) out << (k ? ", " : "") << space.shape[k];
  out << "], \"low\": [";
  // Box bounds as float32 values, as numpy's tolist() of the float32 arrays.
  auto bound = [&](double v) {
    return space.dtype == Dtype::Float32 ? number(static_cast<float>(v)) : number(v);
  };
  for (size_t k = 0; k < space.low.size(); ++k) out << (k ? ", " : "") << bound(space.low[k]);
  out << "], \"high\": [";
  for (size_t k = 0; k < space.high.size(); ++k) out << (k ? ", " : "") << bound(space.high[k]);
  out << "]}";
  return out.str();
}

// What Gymnasium 1.x registers for the ids lockstep has (none for the
// others): the fields its EnvSpec.to_json() prints that differ between them,
// written as it prints them (LunarLander's threshold is an int), and what
// recovering the environment needs.
struct GymnasiumSpec {
  const char *id, *entry_point, *reward_threshold, *max_episode_steps, *kwargs, *vector_entry_point,
      *requirement;
};
constexpr const char* kClassic = "gymnasium.envs.classic_control.";
constexpr GymnasiumSpec kGymnasiumSpecs[] = {
    {"CartPole-v1", "cartpole:CartPoleEnv", "475.0", "500", "{}", "cartpole:CartPoleVectorEnv",
     "gymnasium>=1.0"},
    {"CartPole-v0", "cartpole:CartPoleEnv", "195.0", "200", "{}", "cartpole:CartPoleVectorEnv",
     "gymnasium>=1.0"},
    {"MountainCar-v0", "mountain_car:MountainCarEnv", "-110.0", "200", "{}", nullptr,
     "gymnasium>=1.0"},
    {"MountainCarContinuous-v0", "continuous_mountain_car:Continuous_MountainCarEnv", "90.0", "999",
     "{}", nullptr, "gymnasium>=1.0"},
    {"Pendulum-v1", "pendulum:PendulumEnv", "null", "200", "{}", nullptr, "gymnasium>=1.0"},
    {"Acrobot-v1", "acrobot:AcrobotEnv", "-100.0", "500", "{}", nullptr, "gymnasium>=1.0"},
    {"CliffWalking-v1", "gymnasium.envs.toy_text.cliffwalking:CliffWalkingEnv", "null", "null",
     "{}", nullptr, "gymnasium>=1.0"},
    {"LunarLander-v3", "gymnasium.envs.box2d.lunar_lander:LunarLander", "200", "1000", "{}",
     nullptr, "gymnasium[box2d]>=1.0"},
    {"LunarLanderContinuous-v3", "gymnasium.envs.box2d.lunar_lander:LunarLander", "200", "1000",
     "{\"continuous\": true}", nullptr, "gymnasium[box2d]>=1.0"},
};
const GymnasiumSpec* gymnasium_spec(const std::string& id) {
  for (const GymnasiumSpec& s : kGymnasiumSpecs)
    if (id == s.id) return &s;
  return nullptr;
}
// EnvSpec.to_json() as Gymnasium 1.x prints it (classic-control entry points
// are given without their package).
std::string gymnasium_spec_json(const GymnasiumSpec& s) {
  const auto entry = [](const char* point) {
    const std::string p = point;
    return io::json_string(p.rfind("gymnasium.", 0) == 0 ? p : kClassic + p);
  };
  std::ostringstream out;
  out << "{\"id\": " << io::json_string(s.id) << ", \"entry_point\": " << entry(s.entry_point)
      << ", \"reward_threshold\": " << s.reward_threshold
      << ", \"nondeterministic\": false, \"max_episode_steps\": " << s.max_episode_steps
      << ", \"order_enforce\": true, \"disable_env_checker\": false, \"kwargs\": " << s.kwargs
      << ", \"additional_wrappers\": [], \"vector_entry_point\": "
      << (s.vector_entry_point ? entry(s.vector_entry_point) : "null") << "}";
  return out.str();
}

constexpr const char* kDatasetKind = "lockstep dataset";
constexpr const char* kMinariVersion = "0.5.3";  // the Minari whose layout this writes

// Minari ids: namespace/name-vN, the namespace nested as Minari's own
// ("mujoco/halfcheetah/expert-v0"); each part a plain file name (not "." or
// "..", no control character), so the dataset stays inside its root.
void check_dataset_id(const std::string& id, bool derived) {
  std::vector<std::string> parts;
  for (size_t start = 0;;) {
    const size_t slash = id.find('/', start);
    parts.push_back(id.substr(start, slash == std::string::npos ? slash : slash - start));
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  bool plain = parts.size() >= 2;
  for (const std::string& part : parts)
    plain = plain && !part.empty() && part != "." && part != ".." &&
            part.find_first_not_of(
                "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                "0123456789_.-") == std::string::npos;
  const std::string& name = parts.back();
  const size_t v = name.rfind("-v");
  plain = plain && v != std::string::npos && v > 0 && v + 2 < name.size() &&
          name.find_first_not_of("0123456789", v + 2) == std::string::npos;
  if (plain) return;
  std::string shown;
  for (unsigned char ch : id.substr(0, 80)) shown += ch < 0x20 || ch == 0x7f ? '?' : char(ch);
  throw InputError(derived ? "the dataset id derived from the run folder's name ('" + shown +
                                 "') is not of the form namespace/name-vN; give --dataset-id"
                           : "--dataset-id must be namespace/name-vN (letters, digits, '_', '.' "
                             "and '-'; no part '.' or '..'), got '" +
                                 shown + "'");
}

// Calls fn with a state array's values, typed as they are stored.
template <class Fn>
void visit_values(const BufferView& b, Fn&& fn) {
  switch (b.dtype) {
    case Dtype::Float64:
      return fn(static_cast<const double*>(b.data));
    case Dtype::Float32:
      return fn(static_cast<const float*>(b.data));
    case Dtype::Int32:
      return fn(static_cast<const int32_t*>(b.data));
    case Dtype::UInt32:
      return fn(static_cast<const uint32_t*>(b.data));
    case Dtype::UInt64:
      return fn(static_cast<const uint64_t*>(b.data));
    case Dtype::UInt8:
    case Dtype::Bool:
      return fn(static_cast<const uint8_t*>(b.data));
    case Dtype::Int64:
      return fn(static_cast<const int64_t*>(b.data));
  }
}

// What every writer is told about the collection.
struct DatasetInfo {
  EnvSpec spec;
  std::vector<std::string> state_names;  // infos/<name>
  uint64_t seed = 0;
  std::string algorithm;  // "random", "heuristic" or "ALGO (latest, step N)"
  uint64_t policy_step = 0;
  size_t instances = 0;
  RowLayout layout;          // of the episodes' rows
  bool from_replay = false;  // episodes of a run's replay buffer (no reset identity, no infos)
};

// --- Writers: episodes arrive in start order, each once -----------------------------------------

// Minari's HDF5 layout: a group episode_<id> per episode (observations T + 1
// rows, the rest T; infos T + 1 rows as the DataCollector writes them: the
// state at the reset, then after each step), Minari's reward statistics and
// lockstep's own reset identity as attributes.
class MinariWriter {
 public:
  MinariWriter(const fs::path& data_dir, const DatasetInfo& info, io::H5Layout layout)
      : info_(info),
        file_((fs::create_directories(data_dir), (data_dir / "main_data.hdf5").string()), false,
              false, layout) {
    file_.attribute("kind", kDatasetKind);  // what lets a later export --force replace it
  }

  // Writes the episode; its record is free again at once.
  void write(EpisodeRows* record, std::vector<EpisodeRows*>& freed) {
    const EpisodeRows& e = *record;
    const std::string g = "episode_" + std::to_string(episodes_);
    const uint64_t t = e.steps();
    const EnvSpec& spec = info_.spec;
    const size_t d = spec.observation_space.flat_size(), ad = spec.action_space.flat_size();
    file_.create_group(g);
    file_.attribute(g, "id", static_cast<int64_t>(episodes_));
    file_.attribute(g, "total_steps", static_cast<int64_t>(t));
    const RowLayout& l = info_.layout;
    observations_.clear();
    append_field(e, l, 0, d, 0, t + 1, observations_);
    rewards_.clear();
    append_field(e, l, l.reward, 1, 0, t, rewards_);
    const RewardStats r = reward_stats(rewards_, scratch_);
    file_.attribute(g, "rewards_sum", r.sum);
    file_.attribute(g, "rewards_mean", r.mean);
    file_.attribute(g, "rewards_std", r.std);
    file_.attribute(g, "rewards_max", r.max);
    file_.attribute(g, "rewards_min", r.min);
    // Not Minari's "seed" (a Gymnasium reset seed, which would not reproduce
    // this episode): lockstep's own reset stream (seed, purpose, instance) at
    // the word counter its reset began at.
    if (info_.from_replay) {
      // A training episode: the training instance and the slot (in written
      // order) its first row was stored at.
      file_.attribute(g, "lockstep_source", std::string("replay"));
      file_.attribute(g, "lockstep_instance", static_cast<int64_t>(e.instance));
      file_.attribute(g, "lockstep_replay_slot", static_cast<int64_t>(e.replay_slot));
    } else {
      file_.attribute(g, "lockstep_seed", static_cast<int64_t>(info_.seed));
      file_.attribute(g, "lockstep_reset_stream", std::string("export_reset"));
      file_.attribute(g, "lockstep_instance", static_cast<int64_t>(e.instance));
      file_.attribute(g, "lockstep_instance_episode", static_cast<int64_t>(e.instance_episode));
      file_.attribute(g, "lockstep_reset_counter", static_cast<int64_t>(e.reset_counter));
    }
    if (spec.observation_space.dtype == Dtype::UInt8) {
      // The space's own dtype and shape (MinAtar's 10x10xC bytes), back from the float copy.
      const double scale = 1.0 / byte_float_scale(spec.observation_space);
      bytes_.resize(observations_.size());
      for (size_t k = 0; k < bytes_.size(); ++k)
        bytes_[k] =
            static_cast<uint8_t>(std::lround(static_cast<double>(observations_[k]) * scale));
      std::vector<uint64_t> dims = {t + 1};
      for (size_t extent : spec.observation_space.shape) dims.push_back(extent);
      file_.write_chunked(g + "/observations", Dtype::UInt8, bytes_.data(), dims);
    } else {
      file_.write_chunked(g + "/observations", Dtype::Float32, observations_.data(), {t + 1, d});
    }
    if (spec.action_space.is_discrete()) {
      int_actions_.clear();
      append_field(e, l, l.action, 1, 0, t, int_actions_);
      file_.write_chunked(g + "/actions", Dtype::Int64, int_actions_.data(), {t});
    } else {
      float_actions_.clear();
      append_field(e, l, l.action, ad, 0, t, float_actions_);
      file_.write_chunked(g + "/actions", Dtype::Float32, float_actions_.data(), {t, ad});
    }
    file_.write_chunked(g + "/rewards", Dtype::Float64, rewards_.data(), {t});
    flags_.clear();
    append_field(e, l, l.flags, 1, 0, t, flags_);
    file_.write_chunked(g + "/terminations", Dtype::Bool, flags_.data(), {t});
    flags_.clear();
    append_field(e, l, l.flags + 1, 1, 0, t, flags_);
    file_.write_chunked(g + "/truncations", Dtype::Bool, flags_.data(), {t});
    for (size_t c = 0; c < info_.state_names.size(); ++c) {
      state_.clear();
      append_field(e, l, l.state + c * sizeof(double), 1, 0, t + 1, state_);
      file_.write_chunked(g + "/infos/" + info_.state_names[c], Dtype::Float64, state_.data(),
                          {t + 1});
    }
    ++episodes_;
    freed.push_back(record);
  }

  void commit() { file_.commit(); }

 private:
  const DatasetInfo& info_;
  io::H5Writer file_;
  uint64_t episodes_ = 0;  // written so far: the next episode's id
  // Each field of the episode in turn, de-interleaved from its rows.
  std::vector<float> observations_, float_actions_;
  std::vector<int64_t> int_actions_;
  std::vector<double> rewards_, state_, scratch_;
  std::vector<uint8_t> bytes_, flags_;
};

// D4RL's flat layout: every field one array of all steps, the episodes one
// after another in start order; infos/<state> the state before each step;
// metadata/* scalar datasets (which D4RL's get_dataset collects). Episodes
// are kept for a block of rows, de-interleaved into a staging set in
// parallel, and appended by a background thread while the next block is
// collected (two staging sets; appends stay in block order, so the bytes are
// the same as written in line).
class D4rlWriter {
 public:
  static constexpr uint64_t kBlockRows = 1 << 16;

  D4rlWriter(const fs::path& path, const DatasetInfo& info, io::H5Layout layout, ThreadPool& pool)
      : info_(info),
        pool_(pool),
        d_(info.spec.observation_space.flat_size()),
        ad_(info.spec.action_space.flat_size()),
        discrete_(info.spec.action_space.is_discrete()),
        file_(path.string(), false, false, layout) {
    file_.attribute("kind", kDatasetKind);
    // Chunks of about 1 MiB (whole chunks per appended block where they fit).
    const auto rows_of = [](size_t row_bytes) {
      return std::max<uint64_t>(1, (uint64_t{1} << 20) / std::max<size_t>(row_bytes, 1));
    };
    const size_t obs_row = d_ * sizeof(float);
    observations_id_ = file_.begin_rows("observations", Dtype::Float32, {d_}, rows_of(obs_row));
    next_observations_id_ =
        file_.begin_rows("next_observations", Dtype::Float32, {d_}, rows_of(obs_row));
    actions_id_ = discrete_ ? file_.begin_rows("actions", Dtype::Int64, {}, rows_of(8))
                            : file_.begin_rows("actions", Dtype::Float32, {ad_}, rows_of(4 * ad_));
    rewards_id_ = file_.begin_rows("rewards", Dtype::Float32, {}, rows_of(4));  // D4RL's float32
    terminals_id_ = file_.begin_rows("terminals", Dtype::Bool, {}, rows_of(1));
    timeouts_id_ = file_.begin_rows("timeouts", Dtype::Bool, {}, rows_of(1));
    for (const std::string& name : info.state_names)
      state_ids_.push_back(file_.begin_rows("infos/" + name, Dtype::Float64, {}, rows_of(8)));
    for (Staging& set : staging_) set.state.resize(info.state_names.size());
  }
  ~D4rlWriter() {
    if (appending_.joinable()) appending_.join();  // an error: the file is dropped uncommitted
  }

  // Keeps the episode for the current block; a full block is staged and
  // appended, and its records are free again.
  void write(EpisodeRows* e, std::vector<EpisodeRows*>& freed) {
    block_.push_back(e);
    block_first_.push_back(rows_);
    rows_ += e->steps();
    if (rows_ >= kBlockRows) flush(freed);
  }

  void commit(std::vector<EpisodeRows*>& freed) {
    flush(freed);
    wait_for_append();
    for (int64_t id : {observations_id_, next_observations_id_, actions_id_, rewards_id_,
                       terminals_id_, timeouts_id_})
      file_.end_array(id);
    for (int64_t id : state_ids_) file_.end_array(id);
    file_.scalar("metadata/algorithm", info_.algorithm);
    file_.scalar("metadata/policy_step", static_cast<int64_t>(info_.policy_step));
    file_.scalar("metadata/env_id", info_.spec.id);
    file_.scalar("metadata/lockstep_seed", static_cast<int64_t>(info_.seed));
    file_.scalar("metadata/lockstep_instances", static_cast<int64_t>(info_.instances));
    file_.scalar("metadata/source", std::string(info_.from_replay ? "replay" : "policy"));
    file_.scalar("metadata/episode_selection",
                 info_.from_replay ? kReplaySelectionRule : kEpisodeSelectionRule);
    file_.commit();
  }

 private:
  // One block's rows, field by field. The arrays only grow, so a block does
  // not zero-fill them again.
  struct Staging {
    std::vector<float> observations, next_observations, float_actions, rewards;
    std::vector<int64_t> int_actions;
    std::vector<uint8_t> terminals, timeouts;
    std::vector<std::vector<double>> state;
    uint64_t rows = 0;
  };

  // Episode j of the block goes to staging rows [block_first_[j], + its steps):
  // each episode is de-interleaved on its own, in parallel; then the set is
  // handed to the appending thread.
  void flush(std::vector<EpisodeRows*>& freed) {
    if (rows_ == 0) return;
    Staging& set = staging_[next_set_];
    if (rows_ * d_ > set.observations.size()) {
      const size_t rows = std::max<size_t>(rows_, kBlockRows + kBlockRows / 4);
      set.observations.resize(rows * d_);
      set.next_observations.resize(rows * d_);
      (discrete_ ? set.int_actions.resize(rows) : set.float_actions.resize(rows * ad_));
      set.rewards.resize(rows);
      set.terminals.resize(rows);
      set.timeouts.resize(rows);
      for (auto& column : set.state) column.resize(rows);
    }
    pool_.for_each_shard(block_.size(), 64, [&](size_t, size_t first, size_t last) {
      for (size_t j = first; j < last; ++j) gather(*block_[j], block_first_[j], set);
    });
    set.rows = rows_;
    freed.insert(freed.end(), block_.begin(), block_.end());
    block_.clear();
    block_first_.clear();
    rows_ = 0;
    wait_for_append();  // the other set's block first: appends in block order
    appending_ = std::thread([this, &set] {
      try {
        append(set);
      } catch (...) {
        append_error_ = std::current_exception();
      }
    });
    next_set_ ^= 1;
  }

  void wait_for_append() {
    if (appending_.joinable()) appending_.join();
    if (append_error_) std::rethrow_exception(std::exchange(append_error_, nullptr));
  }

  void append(const Staging& set) {
    const uint64_t n = set.rows;
    file_.append_rows(observations_id_, Dtype::Float32, n, set.observations.data());
    file_.append_rows(next_observations_id_, Dtype::Float32, n, set.next_observations.data());
    if (discrete_)
      file_.append_rows(actions_id_, Dtype::Int64, n, set.int_actions.data());
    else
      file_.append_rows(actions_id_, Dtype::Float32, n, set.float_actions.data());
    file_.append_rows(rewards_id_, Dtype::Float32, n, set.rewards.data());
    file_.append_rows(terminals_id_, Dtype::Bool, n, set.terminals.data());
    file_.append_rows(timeouts_id_, Dtype::Bool, n, set.timeouts.data());
    for (size_t c = 0; c < set.state.size(); ++c)
      file_.append_rows(state_ids_[c], Dtype::Float64, n, set.state[c].data());
  }

  // One episode's rows into staging rows from `at`.
  void gather(const EpisodeRows& e, size_t at, Staging& set) {
    const uint64_t t = e.steps();
    const RowLayout& l = info_.layout;
    float* obs = set.observations.data() + at * d_;
    float* next = set.next_observations.data() + at * d_;
    // Observation k + 1 is next_observations[k] and (but the last) observations[k + 1].
    copy_floats(obs, e.row(0, l), d_);
    for (uint64_t k = 0; k < t; ++k) {
      const uint8_t* row = e.row(k, l);
      const uint8_t* after = e.row(k + 1, l);
      copy_floats(next + k * d_, after, d_);
      if (k + 1 < t) copy_floats(obs + (k + 1) * d_, after, d_);
      if (discrete_)
        std::memcpy(&set.int_actions[at + k], row + l.action, sizeof(int64_t));
      else
        std::memcpy(&set.float_actions[(at + k) * ad_], row + l.action, ad_ * sizeof(float));
      // float32 converted here: a plain cast, the bits of HDF5's conversion at a fraction of its
      // cost.
      double reward;
      std::memcpy(&reward, row + l.reward, sizeof reward);
      set.rewards[at + k] = static_cast<float>(reward);
      set.terminals[at + k] = row[l.flags];
      set.timeouts[at + k] = row[l.flags + 1];
      for (size_t c = 0; c < set.state.size(); ++c)
        std::memcpy(&set.state[c][at + k], row + l.state + c * sizeof(double), sizeof(double));
    }
  }

  const DatasetInfo& info_;
  ThreadPool& pool_;
  size_t d_, ad_;
  bool discrete_;
  io::H5Writer file_;
  int64_t observations_id_, next_observations_id_, actions_id_, rewards_id_, terminals_id_,
      timeouts_id_;
  std::vector<int64_t> state_ids_;
  std::vector<EpisodeRows*> block_;  // this block's episodes, in dataset order
  std::vector<size_t> block_first_;  // ... and the staging row each begins at
  uint64_t rows_ = 0;                // staged in the current block
  Staging staging_[2];
  int next_set_ = 0;
  std::thread appending_;  // appends the previous block's set
  std::exception_ptr append_error_;
};

// Minari's metadata.json, with every key Minari's own writers give it:
// author and author_email as lists, dataset_size in MB of the data folder
// (as MinariStorage.get_size rounds it), the Minari version whose layout
// this is, and what recovering the environment needs.
void write_minari_metadata(const fs::path& data_dir, const std::string& dataset_id,
                           const DatasetInfo& info, const ExportOptions& o, uint64_t steps,
                           size_t episodes) {
  const EnvSpec& spec = info.spec;
  const GymnasiumSpec* gym = gymnasium_spec(spec.id);
  auto list = [](const std::string& value) {
    std::string out = "[";
    if (!value.empty()) out.append(io::json_string(value));
    out.push_back(']');
    return out;
  };
  const char* rule = info.from_replay ? kReplaySelectionRule : kEpisodeSelectionRule;
  std::string description = o.description;
  if (description.empty() && info.from_replay)
    description = spec.id + ": " + std::to_string(episodes) + " training episodes from the " +
                  info.algorithm + " checkpoint's replay buffer (" +
                  std::to_string(info.instances) +
                  " instances), written by `lockstep export "
                  "--source replay`; " +
                  rule + ".";
  else if (description.empty())
    description = spec.id + ": " + std::to_string(episodes) + " episodes of the " + info.algorithm +
                  " policy" + (o.deterministic ? " (deterministic)" : "") +
                  ", collected by `lockstep export` on " + std::to_string(info.instances) +
                  " instances from seed " + std::to_string(info.seed) + "; " + rule + ".";
  std::ostringstream head, tail;
  head << "{\"dataset_id\": " << io::json_string(dataset_id) << ", \"total_episodes\": " << episodes
       << ", \"total_steps\": " << steps << ", \"data_format\": \"hdf5\""
       << ", \"observation_space\": " << io::json_string(space_json(spec.observation_space))
       << ", \"action_space\": " << io::json_string(space_json(spec.action_space));
  if (gym) head << ", \"env_spec\": " << io::json_string(gymnasium_spec_json(*gym));
  head << ", \"dataset_size\": ";
  tail << ", \"algorithm_name\": " << io::json_string(info.algorithm)
       << ", \"author\": " << list(o.author) << ", \"author_email\": " << list(o.author_email)
       << ", \"code_permalink\": " << io::json_string(o.code_permalink)
       << ", \"description\": " << io::json_string(description) << ", \"minari_version\": \""
       << kMinariVersion << "\"";
  if (gym) tail << ", \"requirements\": [" << io::json_string(gym->requirement) << "]";
  tail << ", \"lockstep_seed\": " << info.seed << ", \"lockstep_source\": \""
       << (info.from_replay ? "replay" : "policy") << "\""
       << ", \"lockstep_episode_selection\": " << io::json_string(rule) << "}";
  // The size counts this file too (Minari sums the folder); 0.1 MB steps make
  // the few bytes of the number itself immaterial.
  const double bytes = static_cast<double>(fs::file_size(data_dir / "main_data.hdf5")) +
                       static_cast<double>(head.str().size() + tail.str().size() + 6);
  char size[32];
  std::snprintf(size, sizeof size, "%.1f", std::round(bytes / 1e6 * 10.0) / 10.0);
  io::write_file_atomic(data_dir / "metadata.json", head.str() + size + tail.str());
}

// --- Collection --------------------------------------------------------------------------------

constexpr size_t kPushShard = 256;  // instances per shard of the per-step pushes

struct Collected {
  std::vector<double> returns;  // each written episode's logged return, in dataset order
  uint64_t transitions = 0;
  double seconds = 0;
};

// Steps the actor on N instances and hands each selected episode to `write`
// in start order. Memory holds only the episodes under way and those ended
// but waiting for an earlier-started one: at most about N time limits of rows.
// Every episode record made, and those free to reuse (writers may hold
// records past the collection: it outlives them).
struct EpisodeRecords {
  std::vector<std::unique_ptr<EpisodeRows>> all;
  std::vector<EpisodeRows*> free;
};

template <class Write>
Collected collect(const ExportOptions& o, algos::Actor& actor, const DatasetInfo& info,
                  EpisodeRecords& records, const std::vector<BufferView>& state_views,
                  const std::vector<BufferView>& final_state_views, ThreadPool& pool,
                  Write&& write) {
  const EnvSpec& spec = actor.env_spec();
  const size_t n = o.instances, d = spec.observation_space.flat_size(),
               ad = spec.action_space.flat_size();
  const bool discrete = spec.action_space.is_discrete();
  const bool policy = o.policy != "random" && o.policy != "heuristic";
  const envs::HeuristicPolicy heuristic =
      o.policy == "heuristic" ? envs::find_heuristic(spec.id) : nullptr;
  WrappedVectorEnv& raw = actor.env();
  const size_t components = state_views.size();
  // Each instance's reset stream counter (to name an episode's reset), read
  // from the env's own state.
  const uint64_t* reset_counter = nullptr;
  for (const BufferView& b : raw.state_buffers())
    if (b.name == "reset_counter" && b.count == n && b.dtype == Dtype::UInt64)
      reset_counter = static_cast<const uint64_t*>(b.data);
  if (!reset_counter)
    throw std::logic_error(spec.id + ": no per-instance reset_counter in its state");
  std::vector<uint64_t> counter_at_reset(n, 0), episodes_begun(n, 0);

  std::vector<EpisodeRows*>& free_rows = records.free;
  std::deque<EpisodeRows*> waiting;  // begun, not yet written: start order
  // Each instance's recorded episode (or none), and where its newest row is:
  // the per-step stores touch only the row, not the record.
  std::vector<EpisodeRows*> current(n, nullptr);
  std::vector<uint8_t*> newest(n, nullptr);
  uint64_t next_rank = 0, written = 0, written_steps = 0;
  const auto wanted = [&] { return o.episodes == 0 || next_rank < o.episodes; };
  const RowLayout& l = info.layout;
  // Observation and state into a row (views: the live arrays, or an ended instance's copies).
  const auto put_observation = [&](uint8_t* row, const float* obs,
                                   const std::vector<BufferView>& views, size_t i) {
    for (size_t k = 0; k < d; ++k)
      std::memcpy(row + k * sizeof(float), obs + k, sizeof(float));  // a loop, as copy_floats
    for (size_t c = 0; c < components; ++c) {
      const double value = element_as_double(views[c], i);
      std::memcpy(row + l.state + c * sizeof(double), &value, sizeof value);
    }
  };
  // The row after instance i's newest (its record grown if need be).
  const auto next_row = [&](size_t i) {
    EpisodeRows& e = *current[i];
    const size_t t = static_cast<size_t>(newest[i] - e.bytes.data()) / l.bytes + 1;
    if ((t + 1) * l.bytes <= e.bytes.size()) return newest[i] += l.bytes;
    return newest[i] = e.open_row(t, l);
  };
  // Instance i's new episode (just reset): recorded if the rule may want it.
  const auto begin_episode = [&](size_t i) {
    const uint64_t begun = episodes_begun[i]++;
    if (!wanted()) {
      current[i] = nullptr;
      newest[i] = nullptr;
      return;
    }
    EpisodeRows* e;
    if (free_rows.empty()) {
      records.all.push_back(std::make_unique<EpisodeRows>());
      e = records.all.back().get();
    } else {
      e = free_rows.back();
      free_rows.pop_back();
    }
    e->rows = 0;
    e->ended = false;
    e->rank = next_rank++;
    e->instance = static_cast<uint32_t>(i);
    e->instance_episode = begun;
    e->reset_counter = counter_at_reset[i];
    newest[i] = e->open_row(0, l);
    put_observation(newest[i], &raw.observations()[i * d], state_views, i);
    current[i] = e;
    waiting.push_back(e);
  };
  const auto done = [&] { return o.episodes ? written >= o.episodes : written_steps >= o.steps; };

  // Each instance's first episode: its reset at counter 0.
  for (size_t i = 0; i < n; ++i) begin_episode(i);
  std::copy_n(reset_counter, n, counter_at_reset.begin());

  std::vector<int32_t> int_actions(discrete ? n : 0);
  std::vector<float> float_actions(discrete ? 0 : n * ad);
  RngStream random_actions(info.seed, StreamPurpose::ExportActions, 0xFFFFFFu);
  const std::vector<double>& low = spec.action_space.low;
  const std::vector<double>& high = spec.action_space.high;
  const auto start = std::chrono::steady_clock::now();
  for (uint64_t step = 0; !done(); ++step) {
    if (step > 100'000'000)
      throw InputError("export: the policy did not end enough episodes in 100000000 steps");
    if (policy) {
      actor.draw_actions(step, o.deterministic, int_actions, float_actions);
    } else if (heuristic) {
      envs::act_heuristic(heuristic, raw.observations(), n, d, ad, int_actions, float_actions);
    } else if (discrete) {
      for (size_t i = 0; i < n; ++i)
        int_actions[i] = static_cast<int32_t>(
            random_actions.uniform_int(static_cast<uint32_t>(spec.action_space.n)));
    } else {
      for (size_t i = 0; i < n; ++i)
        for (size_t k = 0; k < ad; ++k)
          float_actions[i * ad + k] = static_cast<float>(random_actions.uniform(low[k], high[k]));
    }
    if (discrete)
      actor.step(std::span<const int32_t>(int_actions));
    else
      actor.step(std::span<const float>(float_actions));
    const auto rewards = raw.rewards();
    const auto terminated = raw.terminated(), truncated = raw.truncated();
    const auto obs = raw.observations();
    // Each instance's record is its own: any fixed cut of the instances will do.
    pool.for_each_shard(n, kPushShard, [&](size_t, size_t first, size_t last) {
      for (size_t i = first; i < last; ++i) {
        uint8_t* row = newest[i];
        if (!row) continue;
        // Row t already holds observation t: action t, reward t and the flags join it.
        if (discrete) {
          const int64_t action = raw.executed_int_actions()[i];
          std::memcpy(row + l.action, &action, sizeof action);
        } else {
          // The action the environment executed: clipped to the space, as Gymnasium's envs clip.
          const float* a = &raw.executed_float_actions()[i * ad];
          for (size_t k = 0; k < ad; ++k) {
            const float action =
                std::clamp(a[k], static_cast<float>(low[k]), static_cast<float>(high[k]));
            std::memcpy(row + l.action + k * sizeof(float), &action, sizeof action);
          }
        }
        std::memcpy(row + l.reward, &rewards[i], sizeof(double));
        row[l.flags] = terminated[i];
        row[l.flags + 1] = truncated[i];
        if (!(terminated[i] | truncated[i])) copy_floats(next_row(i), &obs[i * d], d);
      }
      // The state at the new observations, a component at a time (one dtype
      // switch per component and shard, not per value).
      for (size_t c = 0; c < components; ++c)
        visit_values(state_views[c], [&](const auto* values) {
          for (size_t i = first; i < last; ++i) {
            if (!newest[i] || (terminated[i] | truncated[i])) continue;
            const double value = static_cast<double>(values[i]);
            std::memcpy(newest[i] + l.state + c * sizeof(double), &value, sizeof value);
          }
        });
    });
    // Episodes that ended: their final observation and state, then the next episode.
    const auto final_obs = raw.final_observations();
    for (const EpisodeEnd& end : raw.finished_episodes()) {
      const size_t i = end.instance;
      if (EpisodeRows* e = current[i]) {
        uint8_t* row = next_row(i);
        put_observation(row, &final_obs[i * d], final_state_views, i);
        e->rows = static_cast<size_t>(row - e->bytes.data()) / l.bytes + 1;
        e->logged_return = end.episode_return;
        e->ended = true;
      }
      begin_episode(i);
    }
    for (const EpisodeEnd& end : raw.finished_episodes())
      counter_at_reset[end.instance] = reset_counter[end.instance];
    // Written in start order, as soon as every earlier-started episode has ended.
    while (!done() && !waiting.empty() && waiting.front()->ended) {
      EpisodeRows* e = waiting.front();
      waiting.pop_front();
      ++written;
      written_steps += e->steps();
      write(e, free_rows);
    }
  }
  Collected c;
  c.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  c.transitions = written_steps;
  return c;
}

// A run's replay buffer as episodes: every episode whose first and last
// rows are stored (the oldest, cut by the ring, and those still under way are
// left out), in the order they start (slot, then instance) as the policy
// export's rule, the first E (or S steps' worth) of them, or all.
template <class Write>
Collected collect_replay(const ExportOptions& o, const ReplayBuffer& replay,
                         const DatasetInfo& info, EpisodeRecords& records,
                         const std::string& keep_key, Write&& write) {
  const auto start = std::chrono::steady_clock::now();
  const ReplaySpec& spec = replay.spec();
  const size_t n = spec.instances, d = spec.obs_dim, ad = spec.action_dim;
  const size_t stored = replay.stored_slots();
  // written_slot: the slot number in written order (the ring's age + the slots it dropped).
  const RowLayout& l = info.layout;
  std::vector<float> obs(d);
  uint64_t rank = 0, written = 0, written_steps = 0;
  const auto done = [&] {
    return (o.episodes && written >= o.episodes) || (o.steps && written_steps >= o.steps);
  };
  for (size_t age = 0; age < stored && !done(); ++age) {
    const size_t first_slot = replay.slot_at_age(age);
    for (size_t i = 0; i < n && !done(); ++i) {
      if (!replay.begins_episode(first_slot, i)) continue;
      size_t last = age;
      while (last < stored && !replay.terminated(replay.slot_at_age(last), i) &&
             !replay.truncated(replay.slot_at_age(last), i))
        ++last;
      if (last == stored) continue;  // under way when the checkpoint was taken
      if (records.free.empty()) records.all.push_back(std::make_unique<EpisodeRows>());
      EpisodeRows* e = records.free.empty() ? records.all.back().get() : records.free.back();
      if (!records.free.empty()) records.free.pop_back();
      e->rank = rank++;
      e->instance = static_cast<uint32_t>(i);
      e->instance_episode = 0;
      e->reset_counter = 0;
      e->replay_slot = age;
      double episode_return = 0;
      for (size_t a = age; a <= last; ++a) {
        const size_t slot = replay.slot_at_age(a);
        uint8_t* row = e->open_row(a - age, l);
        replay.observation(slot, i, obs.data());
        copy_floats(row, obs.data(), d);
        if (spec.discrete) {
          const int64_t action = replay.action(slot, i);
          std::memcpy(row + l.action, &action, sizeof action);
        } else {
          std::memcpy(row + l.action, replay.float_action(slot, i), ad * sizeof(float));
        }
        const double reward = replay.reward(slot, i);  // stored as float32
        episode_return += reward;
        std::memcpy(row + l.reward, &reward, sizeof reward);
        row[l.flags] = replay.terminated(slot, i);
        row[l.flags + 1] = replay.truncated(slot, i);
      }
      if (!replay.end_observation(replay.slot_at_age(last), i, obs.data()))
        throw InputError("--source replay: " + o.run_dir +
                         "'s replay keeps no final observation of a termination, so its "
                         "episodes cannot be written whole (train with " +
                         keep_key + " = true)");
      copy_floats(e->open_row(last - age + 1, l), obs.data(), d);
      e->rows = last - age + 2;
      e->logged_return = episode_return;
      e->ended = true;
      ++written;
      written_steps += e->steps();
      write(e, records.free);
    }
  }
  if (written == 0)
    throw InputError("--source replay: the checkpoint's replay holds no complete episode");
  Collected c;
  c.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  c.transitions = written_steps;
  return c;
}

}  // namespace

ExportResult export_dataset(const ExportOptions& o) {
  if (o.format != "minari" && o.format != "d4rl")
    throw InputError("--format must be minari or d4rl, got '" + o.format + "'");
  if (o.source != "policy" && o.source != "replay")
    throw InputError("--source must be policy or replay, got '" + o.source + "'");
  const bool from_replay = o.source == "replay";
  if (o.episodes && o.steps) throw InputError("give one of --episodes E or --steps S, not both");
  if (!from_replay && !o.episodes && !o.steps)
    throw InputError("give one of --episodes E or --steps S (at least 1)");
  if (from_replay && (o.policy == "random" || o.policy == "heuristic"))
    throw InputError(
        "--source replay writes a checkpoint's replay buffer: --policy must be "
        "latest or checkpoint:step_N, got '" +
        o.policy + "'");
  if (o.instances < 1) throw InputError("--instances must be at least 1");
  if (o.compression != "none" && o.compression != "gzip")
    throw InputError("--compression must be none or gzip, got '" + o.compression + "'");
  if (o.out) io::refuse_protected(*o.out, "--out");
  const fs::path run(o.run_dir);
  // The run's own config (run.h5, never the editable config.toml); the policy:
  // a checkpoint of this run (checked), or random actions.
  const StoredRun stored = open_run(run);
  fs::path checkpoint;
  uint64_t policy_step = 0;
  if (o.policy != "random" && o.policy != "heuristic") {
    std::string name;
    if (o.policy.rfind("checkpoint:", 0) == 0)
      name = o.policy.substr(11);
    else if (o.policy != "latest")
      throw InputError("--policy must be latest, random, heuristic or checkpoint:step_N, got '" +
                       o.policy + "'");
    checkpoint = find_checkpoint(run, name);
    policy_step = checkpoint_steps(checkpoint.filename().string()).value_or(0);
  }
  const algos::AlgorithmConfig* config = stored.algorithm.get();
  // Where it writes, checked before the (long) collection: an existing
  // dataset is replaced only with --force, and only if lockstep wrote it.
  std::string dataset_id;
  fs::path d4rl_path, minari_root;
  if (o.format == "minari") {
    dataset_id =
        o.dataset_id.empty() ? "lockstep/" + run.filename().string() + "-v0" : o.dataset_id;
    check_dataset_id(dataset_id, o.dataset_id.empty());
    minari_root = o.out ? fs::path(*o.out) : run / "datasets";
    const fs::path folder = minari_root / dataset_id;
    if (fs::exists(fs::symlink_status(folder))) {
      if (!o.force)
        throw InputError("dataset '" + dataset_id + "' already exists in " + minari_root.string() +
                         " (pass --force to replace it; only a dataset lockstep exported is "
                         "replaced)");
      require_lockstep_dataset_folder(folder);
    }
  } else {
    d4rl_path =
        o.out ? fs::path(*o.out) : run / "datasets" / (run.filename().string() + "_d4rl.hdf5");
    if (fs::exists(fs::symlink_status(d4rl_path)) && !o.force)
      throw InputError("--out '" + d4rl_path.string() +
                       "' already exists (pass --force to replace it; only a dataset lockstep "
                       "exported is replaced)");
    require_replaceable_file(d4rl_path, "lockstep dataset", "--out");
    const fs::path folder = d4rl_path.parent_path();
    if (folder.filename() == "checkpoints" && fs::exists(folder.parent_path() / "run.h5"))
      throw InputError("--out '" + d4rl_path.string() +
                       "' is inside a run's checkpoints folder, where resume looks for its "
                       "checkpoints; write it elsewhere");
  }
  // The run's seed (or --seed) with export's own stream purposes (ExportReset,
  // ExportActions): states and draws the training never saw.
  const uint64_t seed = o.seed >= 0 ? static_cast<uint64_t>(o.seed) : config->seed();

  ThreadPool pool(o.threads);
  DatasetInfo info;
  info.seed = seed;
  info.policy_step = policy_step;
  info.instances = o.instances;
  info.algorithm = checkpoint.empty() ? o.policy
                                      : stored.algo + " (" + o.policy + ", step " +
                                            std::to_string(policy_step) + ")";
  // --source replay: the trainer as the checkpoint left it, for its replay.
  std::unique_ptr<algos::Trainer> trainer;
  std::unique_ptr<algos::Actor> actor;
  if (from_replay) {
    trainer = config->trainer(pool);
    if (!trainer->replay())
      throw InputError("--source replay: " + o.run_dir + " is a " + stored.algo +
                       " run, which has no replay buffer");
    load_checkpoint(run, checkpoint, trainer->state(), StateScope::Whole);
    info.spec = trainer->env_spec();
    info.from_replay = true;
    info.instances = trainer->replay()->spec().instances;
    info.algorithm =
        stored.algo + " replay (" + o.policy + ", step " + std::to_string(policy_step) + ")";
  } else {
    actor = config->actor(pool, o.instances, seed, algos::ActorUse::Export);
    if (!checkpoint.empty())
      load_checkpoint(run, checkpoint, actor->checkpoint_buffers(), StateScope::Part);
    info.spec = actor->env_spec();
  }
  // infos/<state>: one value per instance, in a dtype a double holds exactly
  // (Space Invaders' two-word boards are left out), at every observation: the
  // final one from the env's copy of an ended instance's state. (A replay
  // keeps no env state.)
  std::vector<BufferView> state_views, final_state_views;
  if (actor && actor->env().keep_final_state()) {
    WrappedVectorEnv& raw = actor->env();
    const std::vector<BufferView> live = raw.physics_state(), kept = raw.final_physics_state();
    for (size_t c = 0; c < live.size(); ++c)
      if (live[c].count == o.instances && live[c].dtype != Dtype::Int64) {
        info.state_names.push_back(live[c].name);
        state_views.push_back(live[c]);
        final_state_views.push_back(kept[c]);
      }
  }
  info.layout = RowLayout(info.spec.observation_space.flat_size(), info.state_names.size(),
                          info.spec.action_space.flat_size(), info.spec.action_space.is_discrete());
  if (actor) actor->reset();
  const io::H5Layout layout{true, o.compression == "gzip" ? 4 : 0};

  ExportResult r;
  r.format = o.format;
  r.env_id = info.spec.id;
  r.algorithm = info.algorithm;
  // Collection and writing interleave; the time spent in the writers is
  // reported as the write's.
  double write_seconds = 0;
  EpisodeRecords records;
  const auto timed = [&](auto&& body) {
    const auto start = std::chrono::steady_clock::now();
    body();
    write_seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  // Episodes from the policy's rollouts or the replay, each handed to the writer.
  const auto collect_from = [&](auto& writer) {
    const auto write = [&](EpisodeRows* e, std::vector<EpisodeRows*>& freed) {
      r.returns.push_back(e->logged_return);
      timed([&] { writer.write(e, freed); });
    };
    return from_replay
               ? collect_replay(o, *trainer->replay(), info, records, stored.algo + ".keep_end_obs",
                                write)
               : collect(o, *actor, info, records, state_views, final_state_views, pool, write);
  };
  Collected c;
  if (o.format == "minari") {
    // The dataset folder is written beside an older export of the same id and
    // takes its place at the end (only with --force, only an export of lockstep's).
    OutputFolder folder(minari_root / dataset_id, o.force, false, require_lockstep_dataset_folder);
    const fs::path data = folder.path() / "data";
    {
      MinariWriter writer(data, info, layout);
      c = collect_from(writer);
      timed([&] { writer.commit(); });
    }
    timed([&] {
      write_minari_metadata(data, dataset_id, info, o, c.transitions, r.returns.size());
      folder.commit();
    });
    r.path = (minari_root / dataset_id / "data").string();
  } else {
    if (d4rl_path.has_parent_path()) fs::create_directories(d4rl_path.parent_path());
    D4rlWriter writer(d4rl_path, info, layout, pool);
    c = collect_from(writer);
    timed([&] { writer.commit(records.free); });
    r.path = d4rl_path.string();
  }
  r.transitions = c.transitions;
  r.write_seconds = write_seconds;
  r.collect_seconds = std::max(0.0, c.seconds - write_seconds);
  return r;
}

}  // namespace lockstep::runner
