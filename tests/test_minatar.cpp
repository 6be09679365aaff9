// MinAtar Breakout and Space Invaders: MinAtar's own transitions replay bit
// for bit, random-policy statistics match MinAtar's, sticky actions and
// difficulty ramping do what their options say, and a stepped batch resumes
// from its state buffers exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"
#include "io/csv.h"
#include "state_copy.h"

using namespace lockstep;
using lockstep::test_support::copy_state;

namespace {

std::string data(const std::string& file) {
  return std::string(LOCKSTEP_TEST_DATA) + "/minatar/" + file;
}

struct GoldenFile {
  const char* file;
  size_t rows;
};
const GoldenFile kBreakoutFiles[] = {{"breakout_transitions.csv.gz", 2310},
                                     {"breakout_coverage_transitions.csv.gz", 17928}};
const GoldenFile kSpaceInvadersFiles[] = {{"space_invaders_transitions.csv.gz", 10658},
                                          {"space_invaders_coverage_transitions.csv.gz", 11908}};

envs::ReplayReport replay(const std::string& id, const ColumnTable& table, int threads = 2) {
  ThreadPool pool(threads);
  VectorEnvOptions options;
  options.shard_size = 97;  // ragged shards
  return envs::replay_transitions(id, table, options, pool, {});
}

void expect_clean(const envs::ReplayReport& report, size_t rows, const std::string& what) {
  EXPECT_EQ(report.rows, rows) << what;
  EXPECT_EQ(report.mismatched_rows, 0u) << what;
  EXPECT_GE(report.columns.size(), 14u) << what;
  for (const auto& c : report.columns) EXPECT_EQ(c.mismatches, 0u) << what << " " << c.name;
}

TEST(MinAtar, GoldenTransitionsReplayBitForBit) {
  for (const GoldenFile& g : kBreakoutFiles) {
    const ColumnTable table = io::read_csv(data(g.file));
    for (const char* id : {"MinAtar/Breakout-v0", "MinAtar/Breakout-v1"})
      expect_clean(replay(id, table), g.rows, std::string(id) + " " + g.file);
  }
  for (const GoldenFile& g : kSpaceInvadersFiles) {
    const ColumnTable table = io::read_csv(data(g.file));
    for (const char* id : {"MinAtar/SpaceInvaders-v0", "MinAtar/SpaceInvaders-v1"})
      expect_clean(replay(id, table, 1), g.rows, std::string(id) + " " + g.file);
  }
}

// The replay can fail: one changed cell is one mismatching row, in its column.
TEST(MinAtar, ReplayFindsAChangedRow) {
  ColumnTable table = io::read_csv(data("breakout_transitions.csv.gz"));
  const auto column = [&](const std::string& name) {
    for (size_t c = 0; c < table.names.size(); ++c)
      if (table.names[c] == name) return c;
    throw std::runtime_error(name);
  };
  std::string& ball_x = table.cells[column("post_ball_x")][40];
  ball_x = ball_x == "3" ? "4" : "3";
  std::string& hex = table.cells[column("obs_after_hex")][41];
  hex[0] = hex[0] == '0' ? '8' : '0';
  const envs::ReplayReport report = replay("MinAtar/Breakout-v0", table);
  EXPECT_EQ(report.mismatched_rows, 2u);
  for (const auto& c : report.columns)
    EXPECT_EQ(c.mismatches, c.name == "post_ball_x" || c.name == "obs_after_hex" ? 1u : 0u)
        << c.name;

  ColumnTable si = io::read_csv(data("space_invaders_transitions.csv.gz"));
  for (size_t c = 0; c < si.names.size(); ++c)
    if (si.names[c] == "sticky_u_hex") si.cells[c][7] = "0x1p-5";  // a repeat where none was
  EXPECT_GT(replay("MinAtar/SpaceInvaders-v0", si).mismatched_rows, 0u);
}

TEST(MinAtar, BadGoldenCellsNameTheFileLineAndColumn) {
  ColumnTable table = io::read_csv(data("breakout_transitions.csv.gz"));
  for (size_t c = 0; c < table.names.size(); ++c)
    if (table.names[c] == "pre_brick_map") table.cells[c][2] = "0101";
  try {
    replay("MinAtar/Breakout-v0", table);
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("breakout_transitions.csv.gz:4: column 'pre_brick_map'"), std::string::npos)
        << what;
  }
}

// Instance i's first episode under uniform random actions (one Philox stream
// per step): the returns and lengths of n episodes.
struct Episodes {
  std::vector<double> returns, lengths;
};
Episodes first_episodes(const std::string& id, size_t n, uint64_t seed) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = n;
  options.float_observations = false;
  auto env = envs::make_vector_env(id, options, pool);
  env->reset(seed);
  Episodes out;
  std::vector<uint8_t> done(n, 0);
  std::vector<int32_t> actions(n);
  const auto num_actions = static_cast<uint32_t>(env->spec().action_space.n);
  size_t finished = 0;
  for (uint32_t t = 0; finished < n; ++t) {
    uniform_ints_at(seed, StreamPurpose::Test, t, num_actions, 0, n, actions.data());
    env->step(std::span<const int32_t>(actions));
    for (const EpisodeEnd& e : env->finished_episodes()) {
      if (done[e.instance]) continue;
      done[e.instance] = 1;
      ++finished;
      out.returns.push_back(e.episode_return);
      out.lengths.push_back(e.length);
    }
  }
  return out;
}

struct Moments {
  double mean = 0, variance = 0;
  size_t n = 0;
};
Moments moments(const std::vector<double>& v) {
  Moments m;
  m.n = v.size();
  for (double x : v) m.mean += x;
  m.mean /= static_cast<double>(m.n);
  for (double x : v) m.variance += (x - m.mean) * (x - m.mean);
  m.variance /= static_cast<double>(m.n);
  return m;
}

// Within 3 standard errors of the difference of the two means.
void expect_same_mean(const Moments& ours, const Moments& theirs, const std::string& what) {
  const double se = std::sqrt(ours.variance / static_cast<double>(ours.n) +
                              theirs.variance / static_cast<double>(theirs.n));
  EXPECT_LT(std::fabs(ours.mean - theirs.mean), 3 * se)
      << what << ": ours " << ours.mean << ", MinAtar's " << theirs.mean << ", se " << se;
}

TEST(MinAtar, RandomPolicyStatisticsMatchMinAtars) {
  const ColumnTable table = io::read_csv(data("random_policy_episodes.csv.gz"));
  const auto& game = table.text("game");
  const auto& action_set = table.text("action_set");
  const std::vector<double> returns = table.numbers("return"), lengths = table.numbers("length");
  struct Case {
    const char* id;
    const char* game;
    const char* action_set;
  };
  for (const Case& c : {Case{"MinAtar/Breakout-v0", "breakout", "full"},
                        Case{"MinAtar/Breakout-v1", "breakout", "minimal"},
                        Case{"MinAtar/SpaceInvaders-v0", "space_invaders", "full"},
                        Case{"MinAtar/SpaceInvaders-v1", "space_invaders", "minimal"}}) {
    Episodes theirs;
    for (size_t r = 0; r < table.rows(); ++r)
      if (game[r] == c.game && action_set[r] == c.action_set) {
        theirs.returns.push_back(returns[r]);
        theirs.lengths.push_back(lengths[r]);
      }
    ASSERT_EQ(theirs.returns.size(), 1000u) << c.id;
    const Episodes ours = first_episodes(c.id, 1000, 7);
    expect_same_mean(moments(ours.returns), moments(theirs.returns), std::string(c.id) + " return");
    expect_same_mean(moments(ours.lengths), moments(theirs.lengths), std::string(c.id) + " length");
  }
}

// sticky_action_prob 1: the first applied action (0, no-op) repeats forever,
// so the paddle never leaves column 4; 0: "left" always moves it.
TEST(MinAtar, StickyActionProbabilityIsHonoured) {
  ThreadPool pool(1);
  for (double p : {0.0, 1.0}) {
    VectorEnvOptions options;
    options.num_envs = 16;
    options.sticky_action_prob = p;
    auto env = envs::make_vector_env("MinAtar/Breakout-v1", options, pool);
    env->reset(3);
    const std::vector<int32_t> left(16, 1);
    env->step(std::span<const int32_t>(left));
    env->step(std::span<const int32_t>(left));
    for (const BufferView& b : env->physics_state()) {
      if (b.name != "pos") continue;
      for (size_t i = 0; i < 16; ++i)
        EXPECT_EQ(static_cast<const uint8_t*>(b.data)[i], p == 0 ? 2 : 4) << p;
    }
  }
  VectorEnvOptions bad;
  bad.sticky_action_prob = 1.5;
  EXPECT_THROW(envs::make_vector_env("MinAtar/Breakout-v1", bad, pool), InputError);
}

// Copy every state buffer of a stepped batch into a fresh one: both then step
// to the same observations, rewards and episode ends.
TEST(MinAtar, StateBuffersResumeExactly) {
  for (const char* id : {"MinAtar/Breakout-v1", "MinAtar/SpaceInvaders-v1"}) {
    ThreadPool pool(2);
    VectorEnvOptions options;
    options.num_envs = 300;
    options.shard_size = 64;
    auto a = envs::make_vector_env(id, options, pool);
    auto b = envs::make_vector_env(id, options, pool);
    a->reset(5);
    b->reset(99);
    const auto n_actions = static_cast<uint32_t>(a->spec().action_space.n);
    std::vector<int32_t> actions(300);
    for (uint32_t t = 0; t < 150; ++t) {
      uniform_ints_at(1, StreamPurpose::Test, t, n_actions, 0, 300, actions.data());
      a->step(std::span<const int32_t>(actions));
    }
    ASSERT_NO_FATAL_FAILURE(copy_state(a->state_buffers(), b->state_buffers()));
    size_t episodes = 0;
    for (uint32_t t = 150; t < 600; ++t) {
      uniform_ints_at(1, StreamPurpose::Test, t, n_actions, 0, 300, actions.data());
      a->step(std::span<const int32_t>(actions));
      b->step(std::span<const int32_t>(actions));
      ASSERT_EQ(std::memcmp(a->observations_u8().data(), b->observations_u8().data(),
                            a->observations_u8().size()),
                0)
          << id << " step " << t;
      ASSERT_EQ(std::memcmp(a->observations().data(), b->observations().data(),
                            a->observations().size_bytes()),
                0)
          << id << " step " << t;
      for (size_t i = 0; i < 300; ++i) ASSERT_EQ(a->rewards()[i], b->rewards()[i]);
      ASSERT_EQ(a->finished_episodes().size(), b->finished_episodes().size());
      episodes += a->finished_episodes().size();
    }
    EXPECT_GT(episodes, 300u) << id;  // resets (and their draws) were exercised
  }
}

// The float copy holds the same 0/1 values as the bytes.
TEST(MinAtar, FloatObservationsEqualTheBytes) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 64;
  auto env = envs::make_vector_env("MinAtar/SpaceInvaders-v0", options, pool);
  EXPECT_EQ(env->observation_dtype(), Dtype::UInt8);
  EXPECT_EQ(env->obs_dim(), 600u);
  env->reset(1);
  std::vector<int32_t> fire(64, 5);
  for (int t = 0; t < 30; ++t) env->step(std::span<const int32_t>(fire));
  size_t ones = 0;
  for (size_t k = 0; k < env->observations_u8().size(); ++k) {
    ASSERT_EQ(env->observations()[k], static_cast<float>(env->observations_u8()[k]));
    ones += env->observations_u8()[k];
  }
  EXPECT_GT(ones, 64u * 25);  // a cannon and 24 aliens each, and bullets
}

}  // namespace

// --- GIFs (lockstep render) ---------------------------------------------------------------

#include <gif_lib.h>

#include <filesystem>

#include "io/gif.h"

namespace {

TEST(Gif, FramesDecodeToTheIndicesWritten) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("lockstep_gif_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / "two.gif";
  const std::vector<io::GifColor> palette = {{0, 0, 0}, {255, 0, 0}, {0, 255, 0}};
  std::vector<std::vector<uint8_t>> frames(2, std::vector<uint8_t>(6 * 4, 0));
  frames[0][5] = 1;
  frames[1][23] = 2;
  io::write_gif(path, 6, 4, palette, frames, 7);
  EXPECT_TRUE(io::is_gif(path));
  int error = 0;
  GifFileType* gif = DGifOpenFileName(path.c_str(), &error);
  ASSERT_NE(gif, nullptr);
  ASSERT_EQ(DGifSlurp(gif), GIF_OK);
  EXPECT_EQ(gif->SWidth, 6);
  EXPECT_EQ(gif->SHeight, 4);
  ASSERT_EQ(gif->ImageCount, 2);
  // Frames after the first hold only the rectangle that changed, drawn over
  // the one before (disposal "do not dispose"); composited, each is whole.
  std::vector<uint8_t> canvas(24, 255);
  for (int f = 0; f < 2; ++f) {
    const SavedImage& image = gif->SavedImages[f];
    const GifImageDesc& desc = image.ImageDesc;
    for (int y = 0; y < desc.Height; ++y)
      for (int x = 0; x < desc.Width; ++x)
        canvas[static_cast<size_t>((desc.Top + y) * 6 + desc.Left + x)] =
            image.RasterBits[y * desc.Width + x];
    for (size_t k = 0; k < 24; ++k) EXPECT_EQ(canvas[k], frames[f][k]) << f << " " << k;
    GraphicsControlBlock control;
    ASSERT_EQ(DGifSavedExtensionToGCB(gif, f, &control), GIF_OK);
    EXPECT_EQ(control.DelayTime, 7);
    EXPECT_EQ(control.DisposalMode, DISPOSE_DO_NOT);
  }
  // Pixels 5 (x 5, y 0) and 23 (x 5, y 3) changed: a 1 x 4 column.
  EXPECT_EQ(gif->SavedImages[0].ImageDesc.Width * gif->SavedImages[0].ImageDesc.Height, 24);
  EXPECT_EQ(gif->SavedImages[1].ImageDesc.Left, 5);
  EXPECT_EQ(gif->SavedImages[1].ImageDesc.Top, 0);
  EXPECT_EQ(gif->SavedImages[1].ImageDesc.Width, 1);
  EXPECT_EQ(gif->SavedImages[1].ImageDesc.Height, 4);
  EXPECT_EQ(gif->SColorMap->Colors[1].Red, 255);
  DGifCloseFile(gif, &error);
  std::filesystem::remove_all(dir);
}

}  // namespace

// --- The book's pixel pipeline -------------------------------------------------------------

#include "engine/pixels.h"

namespace {

TEST(Pixels, FramesAreDrawnScaledAndStackedOldestFirst) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 8;
  auto grid = envs::make_vector_env("MinAtar/Breakout-v1", options, pool);
  VectorEnv* inner = grid.get();
  PixelOptions pixels;  // 84 x 84 x 4
  PixelFrames env(std::move(grid), pixels);
  EXPECT_EQ(env.spec().observation_space.describe(), "Box(0, 255, (84, 84, 4), uint8)");
  EXPECT_EQ(env.spec().frame_stack, 4u);
  env.reset(3);
  // Frame of a grid: cell (y, x) covers pixels [8.4 y, 8.4 (y + 1)); Breakout's
  // channels (paddle, ball, trail, brick) are levels 64, 128, 191, 255, the
  // brightest set one showing.
  auto frame_of = [&](const uint8_t* g) {
    std::vector<uint8_t> frame(84 * 84);
    const uint8_t levels[4] = {64, 128, 191, 255};
    for (size_t y = 0; y < 84; ++y)
      for (size_t x = 0; x < 84; ++x) {
        const size_t cell = (y * 10 / 84) * 10 + x * 10 / 84;
        uint8_t v = 0;
        for (int c = 0; c < 4; ++c)
          if (g[cell * 4 + c]) v = std::max(v, levels[c]);
        frame[y * 84 + x] = v;
      }
    return frame;
  };
  auto expected_frame = [&](size_t i) { return frame_of(&inner->observations_u8()[i * 400]); };
  std::vector<std::vector<std::vector<uint8_t>>> history(8);  // frames of each instance's episode
  for (size_t i = 0; i < 8; ++i) history[i] = {expected_frame(i)};
  std::vector<int32_t> actions(8, 2);  // right
  size_t ended = 0;
  for (int t = 0; t < 40; ++t) {
    for (size_t i = 0; i < 8; ++i) {
      const auto& h = history[i];
      for (size_t p = 0; p < 84 * 84; p += 97)
        for (size_t j = 0; j < 4; ++j) {
          // Frame j of the stack: episode frame (size - 4 + j), clamped to the first.
          const size_t age = h.size() >= 4 - j ? h.size() - 4 + j : 0;
          ASSERT_EQ(env.observations_u8()[i * 28224 + p * 4 + j], h[age][p]) << t << " " << i;
          ASSERT_EQ(env.observations()[i * 28224 + p * 4 + j], h[age][p] / 255.0f);
        }
    }
    env.step(std::span<const int32_t>(actions));
    for (size_t i = 0; i < 8; ++i) {
      if (env.terminated()[i] || env.truncated()[i]) {
        // The final stack: the episode's last frames, then the grid's final observation.
        const auto last = frame_of(&inner->final_observations_u8()[i * 400]);
        for (size_t p = 0; p < 84 * 84; p += 89) {
          EXPECT_EQ(env.final_observations_u8()[i * 28224 + p * 4 + 3], last[p]);
          EXPECT_EQ(env.final_observations_u8()[i * 28224 + p * 4 + 2], history[i].back()[p]);
        }
        history[i] = {expected_frame(i)};
        ++ended;
      } else {
        history[i].push_back(expected_frame(i));
      }
    }
  }
  EXPECT_GT(ended, 8u);
}

}  // namespace
