#include "runner/export.h"

#include <sys/mman.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <new>
#include <sstream>

#include "algos/algorithm.h"
#include "engine/error.h"
#include "engine/lane_column.h"
#include "engine/memory.h"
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
namespace {

// Everything each instance did, step by step (steps are counted from 0 for
// all instances alike, as they step together).
struct Trace {
  size_t n = 0, d = 0, ad = 0;
  LaneColumn<float> observations;   // before each step
  LaneColumn<int64_t> int_actions;  // Gymnasium's Discrete is int64
  LaneColumn<float> float_actions;
  LaneColumn<double> rewards;
  LaneColumn<uint8_t> terminations, truncations;
  std::vector<std::string> state_names;
  std::vector<LaneColumn<double>> state;  // per physics component, before each step

  // Every column doubles at once when the rows run out: refused (one line)
  // when the doubled trace would not fit this machine, before allocating.
  void check_growth(uint64_t transitions) const {
    if (!observations.full()) return;
    long double bytes = observations.bytes() + int_actions.bytes() + float_actions.bytes() +
                        rewards.bytes() + terminations.bytes() + truncations.bytes();
    for (const auto& column : state) bytes += column.bytes();
    MemoryBudget()
        .add("the collected steps", {bytes, 3})  // doubled, plus the old copy while it grows
        .check("the export (" + std::to_string(transitions) +
               " transitions so far; export fewer episodes or steps at a time)");
  }
};

// One finished episode: steps [first, last] of one instance, and its final observation.
struct Episode {
  uint32_t instance = 0;
  uint64_t first = 0, last = 0;
  std::vector<float> final_observation;
  double logged_return = 0;  // the environment's own episode return
  uint64_t steps() const { return last - first + 1; }
};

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

// Gymnasium's EnvSpec.to_json() for the ids Gymnasium registers (empty otherwise).
std::string env_spec_json(const EnvSpec& spec) {
  static const std::pair<const char*, const char*> entry_points[] = {
      {"CartPole", "gymnasium.envs.classic_control.cartpole:CartPoleEnv"},
      {"MountainCar", "gymnasium.envs.classic_control.mountain_car:MountainCarEnv"},
      {"MountainCarContinuous",
       "gymnasium.envs.classic_control.continuous_mountain_car:Continuous_MountainCarEnv"},
      {"Pendulum", "gymnasium.envs.classic_control.pendulum:PendulumEnv"},
      {"Acrobot", "gymnasium.envs.classic_control.acrobot:AcrobotEnv"},
      {"CliffWalking", "gymnasium.envs.toy_text.cliffwalking:CliffWalkingEnv"}};
  const std::string name = spec.id.substr(0, spec.id.find('-'));
  const char* entry = nullptr;
  for (const auto& [env, point] : entry_points)
    if (name == env) entry = point;
  if (!entry || spec.id.find('/') != std::string::npos) return "";
  std::ostringstream out;
  out << "{\"id\": " << io::json_string(spec.id) << ", \"entry_point\": " << io::json_string(entry)
      << ", \"reward_threshold\": "
      << (spec.reward_threshold ? number(*spec.reward_threshold) : "null")
      << ", \"nondeterministic\": false, \"max_episode_steps\": ";
  if (spec.max_episode_steps > 0)
    out << spec.max_episode_steps;
  else
    out << "null";
  out << ", \"order_enforce\": true, \"disable_env_checker\": false, \"kwargs\": {}, "
         "\"additional_wrappers\": [], \"vector_entry_point\": null}";
  return out.str();
}

constexpr const char* kDatasetKind = "lockstep dataset";

// Minari ids: namespace/name-vN, the namespace nested as Minari's own
// ("mujoco/halfcheetah/expert-v0"); each part a plain file name (not "." or
// "..", no control character), so the dataset stays inside its root.
void check_dataset_id(const std::string& id, bool derived) {
  // namespace/.../name-vN: parts of [A-Za-z0-9_.-]+, at least two, none "." or "..".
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

// --- Collection ------------------------------------------------------------------------------

// Element i of a per-instance state array, as a double (exact for every dtype
// but 64-bit values past 2^53, which no env's state holds).
double state_value(const BufferView& b, size_t i) {
  switch (b.dtype) {
    case Dtype::Float64:
      return static_cast<const double*>(b.data)[i];
    case Dtype::Float32:
      return static_cast<const float*>(b.data)[i];
    case Dtype::Int32:
      return static_cast<const int32_t*>(b.data)[i];
    case Dtype::UInt32:
      return static_cast<const uint32_t*>(b.data)[i];
    case Dtype::UInt64:
      return static_cast<double>(static_cast<const uint64_t*>(b.data)[i]);
    case Dtype::UInt8:
    case Dtype::Bool:
      return static_cast<const uint8_t*>(b.data)[i];
    case Dtype::Int64:
      return static_cast<double>(static_cast<const int64_t*>(b.data)[i]);
  }
  return 0;
}

constexpr size_t kPushShard = 256;  // instances per shard of the trace pushes

struct Collected {
  EnvSpec spec;
  Trace trace;
  std::vector<Episode> episodes;  // in the order they ended (step, then instance)
  uint64_t transitions = 0;
  double seconds = 0;
};

Collected collect(const ExportOptions& o, const algos::AlgorithmConfig& config,
                  const fs::path& checkpoint, uint64_t seed) {
  ThreadPool pool(o.threads);
  const std::unique_ptr<algos::Actor> actor =
      config.actor(pool, o.instances, seed, algos::ActorUse::Export);
  const EnvSpec& spec = actor->env_spec();
  const size_t n = o.instances, d = spec.observation_space.flat_size(),
               ad = spec.action_space.flat_size();
  const bool discrete = spec.action_space.is_discrete();
  const bool policy = !checkpoint.empty();
  const envs::HeuristicPolicy heuristic =
      o.policy == "heuristic" ? envs::find_heuristic(spec.id) : nullptr;
  if (policy) load_checkpoint(fs::path(o.run_dir), checkpoint, actor->checkpoint_buffers());
  actor->reset();
  WrappedVectorEnv& raw = actor->env();
  const std::vector<BufferView> physics = raw.physics_state();
  Collected out;
  out.spec = spec;
  Trace& tr = out.trace;
  tr.n = n;
  tr.d = d;
  tr.ad = ad;
  // Minari keeps the environment's state in infos/ (for replays); D4RL has no place for it.
  const bool with_state = o.format == "minari";
  // One value per instance, in a dtype a double holds exactly (Space
  // Invaders' two-word boards are left out: not a per-instance scalar).
  std::vector<BufferView> state_views;
  if (with_state)
    for (const BufferView& b : physics)
      if (b.count == n && b.dtype != Dtype::Int64) {
        tr.state_names.push_back(b.name);
        state_views.push_back(b);
      }
  // Rows per lane a --steps run needs: after vector step t every lane has
  // finished all but its current episode (shorter than the time limit), so
  // the run ends by t = steps / n + limit; one more row holds the observation
  // pushed after the last step. More are made room for if a run needs them,
  // but every reserved row costs its first touch (2 MiB pages are zeroed
  // whole), so the estimate is kept tight.
  const uint64_t limit =
      spec.max_episode_steps > 0 ? static_cast<uint64_t>(spec.max_episode_steps) : 1000;
  const size_t rows = o.steps > 0 ? o.steps / n + limit + 2 : 1024;
  tr.observations = LaneColumn<float>(n, d, rows);
  if (discrete)
    tr.int_actions = LaneColumn<int64_t>(n, 1, rows);
  else
    tr.float_actions = LaneColumn<float>(n, ad, rows);
  tr.rewards = LaneColumn<double>(n, 1, rows);
  tr.terminations = LaneColumn<uint8_t>(n, 1, rows);
  tr.truncations = LaneColumn<uint8_t>(n, 1, rows);
  for (size_t c = 0; c < tr.state_names.size(); ++c) tr.state.emplace_back(n, 1, rows);
  std::vector<uint64_t> first_step(n, 0);
  std::vector<int32_t> int_actions(discrete ? n : 0);
  std::vector<float> float_actions(discrete ? 0 : n * ad);
  RngStream random_actions(seed, StreamPurpose::ExportActions, 0xFFFFFFu);
  // The observation (and physics state) before each step: pushed after the
  // previous step, in the same pass as its action and reward, and once after
  // the reset (so the last step's push leaves one unused row a lane).
  const auto push_state = [&](size_t first, size_t last) {
    const auto current = raw.observations();
    for (size_t i = first; i < last; ++i) {
      tr.observations.push(i, &current[i * d]);
      for (size_t c = 0; c < tr.state.size(); ++c)
        tr.state[c].push(i, state_value(state_views[c], i));
    }
  };
  const auto make_state_room = [&] {
    tr.observations.make_room();
    for (auto& column : tr.state) column.make_room();
  };
  make_state_room();
  push_state(0, n);
  uint64_t complete_steps = 0;
  const auto start = std::chrono::steady_clock::now();
  auto done = [&] {
    return o.episodes ? out.episodes.size() >= o.episodes : complete_steps >= o.steps;
  };
  for (uint64_t step = 0; !done(); ++step) {
    if (step > 100'000'000)
      throw InputError("export: the policy did not end enough episodes in 100000000 steps");
    tr.check_growth(complete_steps);
    if (policy) {
      actor->draw_actions(step, o.deterministic, int_actions, float_actions);
    } else if (heuristic) {
      envs::act_heuristic(heuristic, raw.observations(), n, d, ad, int_actions, float_actions);
    } else if (discrete) {
      for (size_t i = 0; i < n; ++i)
        int_actions[i] = static_cast<int32_t>(
            random_actions.uniform_int(static_cast<uint32_t>(spec.action_space.n)));
    } else {
      for (size_t i = 0; i < n; ++i)
        for (size_t k = 0; k < ad; ++k)
          float_actions[i * ad + k] = static_cast<float>(
              random_actions.uniform(spec.action_space.low[k], spec.action_space.high[k]));
    }
    if (discrete)
      actor->step(std::span<const int32_t>(int_actions));
    else
      actor->step(std::span<const float>(float_actions));
    const auto rewards = raw.rewards();
    const auto terminated = raw.terminated(), truncated = raw.truncated();
    tr.float_actions.make_room();
    tr.int_actions.make_room();
    tr.rewards.make_room();
    tr.terminations.make_room();
    tr.truncations.make_room();
    make_state_room();
    // Each lane's pushes touch only that lane: any fixed cut of the instances will do.
    pool.for_each_shard(n, kPushShard, [&](size_t, size_t first, size_t last) {
      for (size_t i = first; i < last; ++i) {
        if (discrete)
          tr.int_actions.push(i, raw.executed_int_actions()[i]);
        else
          tr.float_actions.push(i, &raw.executed_float_actions()[i * ad]);
        tr.rewards.push(i, rewards[i]);
        tr.terminations.push(i, terminated[i]);
        tr.truncations.push(i, truncated[i]);
      }
      push_state(first, last);
    });
    const auto final_obs = raw.final_observations();
    for (const EpisodeEnd& end : raw.finished_episodes()) {
      const uint32_t i = end.instance;
      if (!done()) {
        Episode e;
        e.instance = i;
        e.first = first_step[i];
        e.last = step;
        e.final_observation.assign(&final_obs[i * d], &final_obs[i * d] + d);
        e.logged_return = end.episode_return;
        complete_steps += e.steps();
        out.episodes.push_back(std::move(e));
      }
      first_step[i] = step + 1;
    }
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (const Episode& e : out.episodes) out.transitions += e.steps();
  return out;
}

// Appends episode e's rows of one of its lane's arrays (width values a row).
template <class T>
void gather(const LaneColumn<T>& column, const Episode& e, std::vector<T>& to) {
  const T* lane = column.lane(e.instance);
  to.insert(to.end(), lane + e.first * column.width(), lane + (e.last + 1) * column.width());
}

// --- Writers ---------------------------------------------------------------------------------

template <class T>
void put(io::H5Writer& out, const std::string& path, Dtype dtype, const std::vector<T>& values,
         std::vector<uint64_t> dims, bool extendible = true) {
  out.write_array(path, dtype, values.data(), dims, extendible);
}

void write_minari(const fs::path& data_dir, const std::string& dataset_id, const EnvSpec& spec,
                  const Collected& c, uint64_t seed, const std::string& algorithm) {
  fs::create_directories(data_dir);
  const Trace& tr = c.trace;
  const size_t d = tr.d, ad = tr.ad;
  {
    io::H5Writer out((data_dir / "main_data.hdf5").string(), false);
    out.attribute("kind", kDatasetKind);  // what lets a later export replace it
    std::vector<float> obs, float_actions;
    std::vector<uint8_t> obs_u8;
    std::vector<int64_t> int_actions;
    std::vector<double> rewards, state;
    std::vector<uint8_t> terminations, truncations;
    for (size_t k = 0; k < c.episodes.size(); ++k) {
      const Episode& e = c.episodes[k];
      const std::string g = "episode_" + std::to_string(k);
      const uint64_t t = e.steps();
      obs.clear();
      gather(tr.observations, e, obs);
      obs.insert(obs.end(), e.final_observation.begin(), e.final_observation.end());
      out.create_group(g);
      out.attribute(g, "id", static_cast<int64_t>(k));
      out.attribute(g, "total_steps", static_cast<int64_t>(t));
      out.attribute(g, "seed", static_cast<int64_t>(seed));
      if (spec.observation_space.dtype == Dtype::UInt8) {
        // The space's own dtype and shape (MinAtar's 10x10xC bytes), back
        // from the collected float copy.
        const double scale = 1.0 / byte_float_scale(spec.observation_space);
        obs_u8.resize(obs.size());
        for (size_t k = 0; k < obs.size(); ++k)
          obs_u8[k] = static_cast<uint8_t>(std::lround(static_cast<double>(obs[k]) * scale));
        std::vector<uint64_t> dims = {t + 1};
        for (size_t extent : spec.observation_space.shape) dims.push_back(extent);
        put(out, g + "/observations", Dtype::UInt8, obs_u8, dims);
      } else {
        put(out, g + "/observations", Dtype::Float32, obs, {t + 1, d});
      }
      if (spec.action_space.is_discrete()) {
        int_actions.clear();
        gather(tr.int_actions, e, int_actions);
        put(out, g + "/actions", Dtype::Int64, int_actions, {t});
      } else {
        float_actions.clear();
        gather(tr.float_actions, e, float_actions);
        put(out, g + "/actions", Dtype::Float32, float_actions, {t, ad});
      }
      rewards.clear();
      gather(tr.rewards, e, rewards);
      put(out, g + "/rewards", Dtype::Float64, rewards, {t});
      terminations.clear();
      gather(tr.terminations, e, terminations);
      put(out, g + "/terminations", Dtype::Bool, terminations, {t});
      truncations.clear();
      gather(tr.truncations, e, truncations);
      put(out, g + "/truncations", Dtype::Bool, truncations, {t});
      // infos/<state>: the environment's state before each step (for replays).
      for (size_t s = 0; s < tr.state_names.size(); ++s) {
        state.clear();
        gather(tr.state[s], e, state);
        put(out, g + "/infos/" + tr.state_names[s], Dtype::Float64, state, {t});
      }
    }
    out.commit();
  }
  std::ostringstream meta;
  meta << "{\"dataset_id\": " << io::json_string(dataset_id)
       << ", \"minari_version\": \"0.5.1\", \"total_episodes\": " << c.episodes.size()
       << ", \"total_steps\": " << c.transitions << ", \"data_format\": \"hdf5\""
       << ", \"observation_space\": " << io::json_string(space_json(spec.observation_space))
       << ", \"action_space\": " << io::json_string(space_json(spec.action_space));
  const std::string env_spec = env_spec_json(spec);
  if (!env_spec.empty()) meta << ", \"env_spec\": " << io::json_string(env_spec);
  meta << ", \"algorithm_name\": " << io::json_string(algorithm)
       << ", \"author\": \"lockstep\", \"code_permalink\": \"lockstep export\"}";
  io::write_file_atomic(data_dir / "metadata.json", meta.str());
}

// D4RL: one flat file; the exported episodes of each instance are one run of
// its lane, so every array is written straight from the lanes, a row range
// per instance (instance by instance, each in time order).
void write_d4rl(const fs::path& path, const EnvSpec& spec, const Collected& c, uint64_t seed,
                const std::string& algorithm, uint64_t policy_step) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  const Trace& tr = c.trace;
  const size_t d = tr.d, ad = tr.ad;
  const uint64_t n = c.transitions;
  const bool discrete = spec.action_space.is_discrete();
  // Each instance's exported rows: [0, last of its last exported episode].
  std::vector<uint64_t> rows(tr.n, 0);
  std::vector<std::vector<const Episode*>> by_instance(tr.n);
  for (const Episode& e : c.episodes) {
    rows[e.instance] = e.last + 1;
    by_instance[e.instance].push_back(&e);
  }
  io::H5Writer out(path.string(), false);
  out.attribute("kind", kDatasetKind);  // what lets a later export replace it
  const std::vector<uint64_t> flat = {n}, obs = {n, d};
  const int64_t observations = out.begin_array("observations", Dtype::Float32, obs);
  const int64_t next_observations = out.begin_array("next_observations", Dtype::Float32, obs);
  const int64_t actions = out.begin_array("actions", discrete ? Dtype::Int64 : Dtype::Float32,
                                          discrete ? flat : std::vector<uint64_t>{n, ad});
  const int64_t rewards = out.begin_array("rewards", Dtype::Float32, flat);  // D4RL's float32
  const int64_t terminals = out.begin_array("terminals", Dtype::Bool, flat);
  const int64_t timeouts = out.begin_array("timeouts", Dtype::Bool, flat);
  std::vector<float> next, rewards32;
  uint64_t offset = 0;
  for (size_t i = 0; i < tr.n; ++i) {
    const uint64_t r = rows[i];
    if (r == 0) continue;
    const float* obs = tr.observations.lane(i);
    out.write_rows(observations, Dtype::Float32, offset, r, obs);
    // next_observations: the lane shifted by one row, with each episode's final observation.
    next.assign(obs + d, obs + (r + 1) * d);
    next.resize(r * d);
    for (const Episode* e : by_instance[i])
      std::copy(e->final_observation.begin(), e->final_observation.end(), &next[e->last * d]);
    out.write_rows(next_observations, Dtype::Float32, offset, r, next.data());
    if (discrete)
      out.write_rows(actions, Dtype::Int64, offset, r, tr.int_actions.lane(i));
    else
      out.write_rows(actions, Dtype::Float32, offset, r, tr.float_actions.lane(i));
    // float32 converted here: a plain cast, the same bits as HDF5's conversion at a
    // fraction of its cost.
    const double* lane_rewards = tr.rewards.lane(i);
    rewards32.resize(r);
    for (uint64_t t = 0; t < r; ++t) rewards32[t] = static_cast<float>(lane_rewards[t]);
    out.write_rows(rewards, Dtype::Float32, offset, r, rewards32.data());
    out.write_rows(terminals, Dtype::Bool, offset, r, tr.terminations.lane(i));
    out.write_rows(timeouts, Dtype::Bool, offset, r, tr.truncations.lane(i));
    offset += r;
  }
  for (int64_t array : {observations, next_observations, actions, rewards, terminals, timeouts})
    out.end_array(array);
  out.create_group("metadata");
  out.attribute("metadata", "algorithm", algorithm);
  out.attribute("metadata", "policy_step", static_cast<int64_t>(policy_step));
  out.attribute("metadata", "seed", static_cast<int64_t>(seed));
  out.attribute("metadata", "env_id", spec.id);
  out.commit();
}

}  // namespace

ExportResult export_dataset(const ExportOptions& o) {
  if (o.format != "minari" && o.format != "d4rl")
    throw InputError("--format must be minari or d4rl, got '" + o.format + "'");
  if ((o.episodes == 0) == (o.steps == 0))
    throw InputError("give one of --episodes E or --steps S (at least 1)");
  if (o.instances < 1) throw InputError("--instances must be at least 1");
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
  const std::string& algo = stored.algo;
  const algos::AlgorithmConfig* config = stored.algorithm.get();
  // Where it writes, checked before the (long) collection.
  std::string dataset_id;
  fs::path d4rl_path;
  if (o.format == "minari") {
    dataset_id =
        o.dataset_id.empty() ? "lockstep/" + run.filename().string() + "-v0" : o.dataset_id;
    check_dataset_id(dataset_id, o.dataset_id.empty());
  } else {
    d4rl_path =
        o.out ? fs::path(*o.out) : run / "datasets" / (run.filename().string() + "_d4rl.hdf5");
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
  Collected c = collect(o, *config, checkpoint, seed);
  if (o.format == "d4rl")  // the file's order: instance by instance, each in time order
    std::stable_sort(c.episodes.begin(), c.episodes.end(), [](const Episode& a, const Episode& b) {
      return a.instance != b.instance ? a.instance < b.instance : a.first < b.first;
    });
  const EnvSpec& spec = c.spec;
  const std::string algorithm =
      o.policy == "random" || o.policy == "heuristic"
          ? o.policy
          : algo + " (" + o.policy + ", step " + std::to_string(policy_step) + ")";
  const auto start = std::chrono::steady_clock::now();
  std::string where;
  if (o.format == "minari") {
    // The dataset folder is written beside an older export of the same id and
    // takes its place at the end (only an export of lockstep's is replaced).
    const fs::path root = o.out ? fs::path(*o.out) : run / "datasets";
    OutputFolder folder(root / dataset_id, true, false, require_lockstep_dataset_folder);
    write_minari(folder.path() / "data", dataset_id, spec, c, seed, algorithm);
    folder.commit();
    where = (root / dataset_id / "data").string();
  } else {
    write_d4rl(d4rl_path, spec, c, seed, algorithm, policy_step);
    where = d4rl_path.string();
  }
  const double write_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ExportResult r;
  r.format = o.format;
  r.path = where;
  r.env_id = spec.id;
  r.algorithm = algorithm;
  r.transitions = c.transitions;
  for (const Episode& e : c.episodes) r.returns.push_back(e.logged_return);
  r.collect_seconds = c.seconds;
  r.write_seconds = write_seconds;
  return r;
}

}  // namespace lockstep::runner
