#pragma once
// A batch of N instances of one environment, stepped together.
//
// `step` fills preallocated structure-of-arrays outputs. Instances whose
// episode ended in this step (terminated or truncated by the time limit) are
// reset in the same step: `observations()` then holds the first observation of
// the new episode and `final_observations()` the last one of the old episode,
// so truncated episodes can be bootstrapped. There is one virtual call per
// batch, never per instance.
#include <array>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/spaces.h"
#include "engine/state.h"

namespace lockstep {

enum class Physics : uint8_t {
  Exact,  // bit-identical to Gymnasium (glibc scalar math)
  Fast,   // SIMD vector math, within a stated ULP tolerance of Gymnasium
};
// Gymnasium's arithmetic mixes NumPy and Python scalars; its bits depend on
// NumPy's promotion rules (see tests/data/README.md). V2 is current NumPy.
enum class NumpySemantics : uint8_t { V2, V1 };

struct VectorEnvOptions {
  size_t num_envs = 1;
  size_t shard_size = 256;  // instances per shard; never derived from --threads
  Physics physics = Physics::Exact;
  NumpySemantics numpy = NumpySemantics::V2;
  int max_episode_steps = -1;  // -1: the spec's limit; 0: none
  // The purpose of the reset streams: training's, or evaluation's or export's
  // (so that with the run's own seed they never meet training's).
  StreamPurpose reset_purpose = StreamPurpose::EnvReset;
  // Grid worlds with obstacles: a custom layout of (x = column, y = row)
  // cells replacing the default one; empty: the default.
  std::vector<std::pair<int, int>> obstacles;
  // MinAtar: the probability that the previous action is repeated instead of
  // the agent's (sticky actions), and Space Invaders' difficulty ramp.
  double sticky_action_prob = 0.1;
  bool difficulty_ramping = true;
  // LunarLander (Gymnasium's constructor arguments): gravity in (-12, 0), and
  // the wind and turbulence that push the lander while no leg touches.
  double gravity = -10.0;
  bool enable_wind = false;
  double wind_power = 15.0;
  double turbulence_power = 1.5;
  // Environments with uint8 observations (MinAtar) also keep a float32 copy
  // of them, converted in the step's own pass, for learners that read floats;
  // false: only the uint8 rows (`lockstep bench env`, uint8 replay).
  bool float_observations = true;
};

// The stream purpose of draws made inside steps, for a given reset purpose
// (training's, evaluation's and export's stay apart as their resets do).
inline StreamPurpose step_purpose_for(StreamPurpose reset) {
  switch (reset) {
    case StreamPurpose::EvalReset:
      return StreamPurpose::EvalStep;
    case StreamPurpose::ExportReset:
      return StreamPurpose::ExportStep;
    default:
      return StreamPurpose::EnvStep;
  }
}

// A picture of one instance as filled polygons in world units, y up, drawn
// in order (Box2D envs; `lockstep render` rasterises it). Colours index
// Scene::Colour.
struct Scene {
  // LunarLander's, then Racing's (from kGrass).
  enum Colour : uint8_t {
    kSky,
    kGround,
    kBody,
    kBodyEdge,
    kFlag,
    kPole,
    kGrass,
    kRoad,
    kLine,
    kWheel,
    kCar,
    kColours
  };
  struct Polygon {
    Colour colour;
    std::vector<std::array<float, 2>> points;
  };
  float width = 0, height = 0;
  float units_per_scale = 1;  // the length `lockstep render --scale` pixels stand for
  std::vector<Polygon> polygons;
};

struct EpisodeEnd {
  uint32_t instance;
  int32_t length;
  double episode_return;
  bool terminated;  // false: truncated by the time limit
};

class ThreadPool;

class VectorEnv {
 public:
  virtual ~VectorEnv() = default;

  const EnvSpec& spec() const { return spec_; }
  size_t num_envs() const { return num_envs_; }
  size_t obs_dim() const { return obs_dim_; }
  size_t action_dim() const { return action_dim_; }  // 1 for Discrete
  int max_episode_steps() const { return max_episode_steps_; }

  // Resets every instance; instance i draws from the stream (seed, the
  // options' reset purpose, i).
  virtual void reset(uint64_t seed) = 0;
  // Discrete envs take num_envs() ints in [0, n); Box envs num_envs() *
  // action_dim() floats (clipped as Gymnasium does; NaN is an error). The wrong
  // kind or count of actions is an InputError naming the problem.
  virtual void step(std::span<const int32_t> actions) = 0;
  virtual void step(std::span<const float> actions) = 0;
  // Every buffer needed to continue exactly (environment SoA state, episode
  // counters, reset stream counters, current observations).
  virtual std::vector<BufferView> state_buffers() = 0;
  // The environment's own physical state, one array per component with one
  // value per instance, named as Gymnasium's state (for datasets and replays).
  virtual std::vector<BufferView> physics_state() = 0;
  // From now on, an instance whose episode ends keeps a copy of its physical
  // state as it was at its final observation (before the reset), for datasets
  // that record the state at every observation. Off by default: it costs a
  // copy per ended episode. Returns false if the env cannot keep one.
  virtual bool keep_final_state() { return false; }
  // Those copies, named and typed as physics_state(): the rows of the
  // instances that ended in the last step (other rows are stale).
  virtual std::vector<BufferView> final_physics_state() { return {}; }
  // Ends the flagged instances' episodes (end[i] != 0) after a step, as if
  // they had terminated in it (with `truncate`: as if a time limit had cut
  // them): each is reported in finished_episodes (in instance order), its
  // last observation becomes its final one and it is reset. Instances whose
  // episode already ended in the step are left alone. For a wrapper's rules
  // (the book's LunarLander shaping, the book's racing curriculum); an env
  // that cannot end episodes early throws InputError.
  virtual void end_episodes(std::span<const uint8_t> end, bool truncate = false);
  // Fills `scene` with instance i as it is now, if the env can draw itself
  // as polygons (Box2D envs); false otherwise.
  virtual bool draw_scene(size_t /*instance*/, Scene& /*scene*/) const { return false; }

  // The observation space's dtype: Float32, or UInt8 (MinAtar's 0/1 grids).
  Dtype observation_dtype() const { return spec_.observation_space.dtype; }
  // Float32 observations [N][obs_dim] (for a UInt8 env, its float copy; empty
  // when the options turned that copy off). Virtual so that a wrapper that
  // leaves them unchanged passes its inner env's through: a copy of its own
  // would be stale after a checkpoint restored the inner env. One call a
  // batch, not one an instance.
  virtual std::span<const float> observations() const { return observations_; }
  std::span<const float> final_observations() const { return final_obs_; }  // rows where done
  // A UInt8 env's own observations, [N][obs_dim]; empty for Float32 envs.
  std::span<const uint8_t> observations_u8() const { return obs_u8_; }
  std::span<const uint8_t> final_observations_u8() const { return final_obs_u8_; }
  std::span<const double> rewards() const { return rewards_; }                 // [N]
  std::span<const uint8_t> terminated() const { return terminated_; }          // [N]
  std::span<const uint8_t> truncated() const { return truncated_; }            // [N]
  std::span<const EpisodeEnd> finished_episodes() const { return finished_; }  // this step

 protected:
  // A wrapper's outputs after its inner env stepped: rewards, flags and the
  // episodes that ended (observations are the wrapper's own business).
  void copy_step_results(const VectorEnv& inner);
  // float_observations: whether a UInt8 env keeps a float copy (Float32 envs always have one).
  VectorEnv(EnvSpec spec, size_t num_envs, int max_episode_steps, bool float_observations = true);

  EnvSpec spec_;
  size_t num_envs_;
  size_t obs_dim_;
  size_t action_dim_;
  int max_episode_steps_;
  SoaArray<float> observations_;
  SoaArray<float> final_obs_;
  SoaArray<uint8_t> obs_u8_;
  SoaArray<uint8_t> final_obs_u8_;
  SoaArray<double> rewards_;
  SoaArray<uint8_t> terminated_;
  SoaArray<uint8_t> truncated_;
  std::vector<EpisodeEnd> finished_;  // capacity num_envs: push_back never allocates
};

}  // namespace lockstep
