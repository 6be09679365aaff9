#pragma once
// MinAtar Breakout (minatar/environments/breakout.py at 4241f24): a paddle
// on the bottom row, one ball moving diagonally, three rows of bricks that
// refill when cleared. The rules and their order are those of
// ../shared/golden/minatar/NOTES.md section 4, checked row by row against
// MinAtar's own transitions (tests/test_minatar.cpp).
//   MinAtar/Breakout-v0: all 6 actions; -v1: the minimal set n, l, r.
// Observation 10 x 10 x 4 uint8: paddle, ball, trail, brick.
#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>

#include "engine/soa_array.h"
#include "envs/minatar/board.h"

namespace lockstep::envs::minatar {

template <bool kMinimalActions>
struct Breakout {
  static constexpr int kChannels = 4;
  enum Channel { kPaddle = 0, kBall = 1, kTrail = 2, kBrick = 3 };
  static constexpr int kPaddleRow = 9, kBallStartRow = 3;
  static constexpr int kPaddleStart = 4;
  // Directions 0 up-left, 1 up-right, 2 down-right, 3 down-left, as (dx, dy).
  static constexpr std::array<int, 4> kDx = {-1, 1, 1, -1}, kDy = {-1, -1, 1, 1};
  static constexpr std::array<uint8_t, 4> kFlipX = {1, 0, 3, 2};  // off a side wall
  static constexpr std::array<uint8_t, 4> kFlipY = {3, 2, 1,
                                                    0};  // off the ceiling, a brick, the paddle
  static constexpr std::array<uint8_t, 4> kFlipXY = {2, 3, 0, 1};  // off the paddle's corner
  // Rows 1..3 full of bricks: bits 10..39 of the board (bricks never go lower,
  // so one 64-bit word holds them).
  static constexpr uint64_t kFullBricks = ((uint64_t{1} << 30) - 1) << 10;

  using Action = int32_t;
  using Obs = uint8_t;
  static constexpr bool kStepDraws = true;
  static constexpr size_t kObsDim = kCells * kChannels;
  static constexpr size_t kActionDim = 1;
  static constexpr std::array<int32_t, 3> kMinimalSet = {kNoop, kLeft, kRight};
  static constexpr int32_t kNumActions = kMinimalActions ? 3 : 6;

  double sticky_action_prob;
  SoaArray<uint8_t> ball_x, ball_y, ball_dir, pos, strike, last_x, last_y, last_action;
  SoaArray<uint64_t> brick_map;  // bit y * 10 + x

  explicit Breakout(const VectorEnvOptions& options)
      : sticky_action_prob(sticky_probability(options)) {}

  void resize(size_t n) {
    for (auto* v : {&ball_x, &ball_y, &ball_dir, &pos, &strike, &last_x, &last_y, &last_action})
      v->assign(n, 0);
    brick_map.assign(n, 0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("ball_x", ball_x);
    visit("ball_y", ball_y);
    visit("ball_dir", ball_dir);
    visit("pos", pos);
    visit("strike", strike);
    visit("last_x", last_x);
    visit("last_y", last_y);
    visit("brick_map", brick_map);
    visit("last_action", last_action);
  }

  // One draw: the ball starts on the left going down-right, or on the right
  // going down-left. last_action is not reset (MinAtar keeps it).
  template <class Rng>
  void reset(size_t i, Rng& rng, uint8_t* obs) {
    const bool right = rng.uniform_int(2) == 1;
    ball_x[i] = last_x[i] = right ? 9 : 0;
    ball_y[i] = last_y[i] = kBallStartRow;
    ball_dir[i] = right ? 3 : 2;
    pos[i] = kPaddleStart;
    strike[i] = 0;
    brick_map[i] = kFullBricks;
    observe(i, obs);
  }

  template <class Draws>
  void step(size_t begin, size_t end, const Action* action, uint8_t* obs, double* reward,
            uint8_t* terminated, Draws& draws) {
    for (size_t i = begin; i < end; ++i) {
      const int32_t a = sticky_action(i, full_action<kMinimalActions>(kMinimalSet, action[i]),
                                      last_action[i], sticky_action_prob, draws);
      // The paddle moves before the ball.
      int paddle = pos[i];
      if (a == kLeft) paddle = std::max(0, paddle - 1);
      if (a == kRight) paddle = std::min(kSize - 1, paddle + 1);
      pos[i] = static_cast<uint8_t>(paddle);

      const int old_x = ball_x[i], old_y = ball_y[i];
      int dir = ball_dir[i];
      int nx = old_x + kDx[dir], ny = old_y + kDy[dir];
      uint64_t bricks = brick_map[i];
      bool struck = false, ended = false;
      double r = 0.0;
      if (nx < 0 || nx > kSize - 1) {  // the side wall first; the ball still moves vertically
        nx = std::clamp(nx, 0, kSize - 1);
        dir = kFlipX[dir];
      }
      const uint64_t brick_bit = ny >= 0 && ny < 6 ? uint64_t{1} << (ny * kSize + nx) : 0;
      if (ny < 0) {
        ny = 0;
        dir = kFlipY[dir];
      } else if (bricks & brick_bit) {
        struck = true;
        // Right after a strike the ball passes into the next brick untouched.
        if (!strike[i]) {
          r = 1.0;
          strike[i] = 1;
          bricks &= ~brick_bit;
          ny = old_y;
          dir = kFlipY[dir];
        }
      } else if (ny == kPaddleRow) {
        if (bricks == 0) bricks = kFullBricks;  // refilled before the paddle test
        if (old_x == paddle) {
          dir = kFlipY[dir];
          ny = old_y;
        } else if (nx == paddle) {
          dir = kFlipXY[dir];
          ny = old_y;
        } else {
          ended = true;
        }
      }
      if (!struck) strike[i] = 0;
      ball_x[i] = static_cast<uint8_t>(nx);
      ball_y[i] = static_cast<uint8_t>(ny);
      ball_dir[i] = static_cast<uint8_t>(dir);
      last_x[i] = static_cast<uint8_t>(old_x);
      last_y[i] = static_cast<uint8_t>(old_y);
      brick_map[i] = bricks;
      reward[i] = r;
      terminated[i] = ended;
      observe(i, obs);
    }
  }

  void observe(size_t i, uint8_t* all_obs) const {
    uint8_t* o = all_obs + i * kObsDim;
    std::memset(o, 0, kObsDim);
    auto cell = [&](int y, int x, int c) -> uint8_t& { return o[(y * kSize + x) * kChannels + c]; };
    cell(kPaddleRow, pos[i], kPaddle) = 1;
    cell(ball_y[i], ball_x[i], kBall) = 1;
    cell(last_y[i], last_x[i], kTrail) = 1;
    for (uint64_t b = brick_map[i]; b != 0; b &= b - 1)
      o[std::countr_zero(b) * kChannels + kBrick] = 1;
  }
};

}  // namespace lockstep::envs::minatar
