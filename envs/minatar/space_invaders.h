#pragma once
// MinAtar Space Invaders (minatar/environments/space_invaders.py at
// 4241f24): a cannon on the bottom row, a wave of 24 aliens marching side to
// side and down, bullets both ways; a cleared wave refills and, with
// difficulty ramping, marches faster. The rules and their order are those of
// ../shared/golden/minatar/NOTES.md section 5, checked row by row against
// MinAtar's own transitions (tests/test_minatar.cpp). The game draws nothing;
// the only randomness is the sticky action.
//   MinAtar/SpaceInvaders-v0: all 6 actions; -v1: the minimal set n, l, r, f.
// Observation 10 x 10 x 6 uint8: cannon, alien, alien_left, alien_right,
// friendly_bullet, enemy_bullet.
#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>

#include "engine/soa_array.h"
#include "envs/minatar/board.h"

namespace lockstep::envs::minatar {

template <bool kMinimalActions>
struct SpaceInvaders {
  static constexpr int kChannels = 6;
  enum Channel { kCannon, kAlien, kAlienLeft, kAlienRight, kFriendlyBullet, kEnemyBullet };
  // MinAtar's constants, with its names.
  static constexpr int shot_cool_down = 5;
  static constexpr int enemy_move_interval_start = 12;
  static constexpr int enemy_move_interval_fastest = 6;
  static constexpr int enemy_shot_interval = 10;
  static constexpr int kCannonRow = 9, kCannonStart = 5;
  static constexpr Board kWave = [] {  // rows 0..3, columns 2..7
    Board b = 0;
    for (int y = 0; y < 4; ++y)
      for (int x = 2; x < 8; ++x) b |= bit(y, x);
    return b;
  }();

  using Action = int32_t;
  using Obs = uint8_t;
  static constexpr bool kStepDraws = true;
  static constexpr size_t kObsDim = kCells * kChannels;
  static constexpr size_t kActionDim = 1;
  static constexpr std::array<int32_t, 4> kMinimalSet = {kNoop, kLeft, kRight, kFire};
  static constexpr int32_t kNumActions = kMinimalActions ? 4 : 6;

  double sticky_action_prob;
  bool ramping;
  SoaArray<uint8_t> pos, shot_timer, ramp_index, last_action;
  SoaArray<int32_t> alien_dir, enemy_move_interval, alien_move_timer, alien_shot_timer;
  // Boards, two words each (bits 0-63, 64-99): [N][2].
  SoaArray<uint64_t> alien_map, f_bullet_map, e_bullet_map;

  explicit SpaceInvaders(const VectorEnvOptions& options)
      : sticky_action_prob(sticky_probability(options)), ramping(options.difficulty_ramping) {}

  void resize(size_t n) {
    for (auto* v : {&pos, &shot_timer, &ramp_index, &last_action}) v->assign(n, 0);
    for (auto* v : {&alien_dir, &enemy_move_interval, &alien_move_timer, &alien_shot_timer})
      v->assign(n, 0);
    for (auto* v : {&alien_map, &f_bullet_map, &e_bullet_map}) v->assign(2 * n, 0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("pos", pos);
    visit("alien_dir", alien_dir);
    visit("enemy_move_interval", enemy_move_interval);
    visit("alien_move_timer", alien_move_timer);
    visit("alien_shot_timer", alien_shot_timer);
    visit("shot_timer", shot_timer);
    visit("ramp_index", ramp_index);
    visit("alien_map", alien_map);
    visit("f_bullet_map", f_bullet_map);
    visit("e_bullet_map", e_bullet_map);
    visit("last_action", last_action);
  }

  // No draws; last_action is not reset (MinAtar keeps it).
  template <class Rng>
  void reset(size_t i, Rng&, uint8_t* obs) {
    pos[i] = kCannonStart;
    store(0, &f_bullet_map[2 * i]);
    store(0, &e_bullet_map[2 * i]);
    store(kWave, &alien_map[2 * i]);
    alien_dir[i] = -1;
    enemy_move_interval[i] = enemy_move_interval_start;
    alien_move_timer[i] = enemy_move_interval_start;
    alien_shot_timer[i] = enemy_shot_interval;
    shot_timer[i] = 0;
    ramp_index[i] = 0;
    observe(i, obs);
  }

  // np.roll of the aliens one column in `dir`, wrapping within each row.
  static Board roll_columns(Board b, int dir) {
    if (dir > 0) return ((b << 1) & ~kColumn0 & kAll) | ((b & kColumn9) >> 9);
    return ((b >> 1) & ~kColumn9) | ((b & kColumn0) << 9);
  }

  template <class Draws>
  void step(size_t begin, size_t end, const Action* action, uint8_t* obs, double* reward,
            uint8_t* terminated, Draws& draws) {
    for (size_t i = begin; i < end; ++i) {
      const int32_t a = sticky_action(i, full_action<kMinimalActions>(kMinimalSet, action[i]),
                                      last_action[i], sticky_action_prob, draws);
      int cannon = pos[i];
      Board aliens = load(&alien_map[2 * i]);
      Board friendly = load(&f_bullet_map[2 * i]);
      Board enemy = load(&e_bullet_map[2 * i]);
      bool ended = false;
      // The cannon: fire has priority, and a blocked fire does nothing.
      if (a == kFire) {
        if (shot_timer[i] == 0) {
          friendly |= bit(kCannonRow, cannon);
          shot_timer[i] = shot_cool_down;
        }
      } else if (a == kLeft) {
        cannon = std::max(0, cannon - 1);
      } else if (a == kRight) {
        cannon = std::min(kSize - 1, cannon + 1);
      }
      // Bullets: friendly up (leaving row 0 they vanish), enemy down.
      friendly >>= kSize;
      enemy = (enemy << kSize) & kAll;
      if (test(enemy, kCannonRow, cannon)) ended = true;
      if (test(aliens, kCannonRow, cannon)) ended = true;
      // The wave moves every alien_move_timer steps: sideways, or at an edge
      // down one row (wrapping, as np.roll does; only on a terminal step).
      if (alien_move_timer[i] == 0) {
        alien_move_timer[i] = std::min(count(aliens), enemy_move_interval[i]);
        const bool at_left = (aliens & kColumn0) != 0, at_right = (aliens & kColumn9) != 0;
        if ((at_left && alien_dir[i] < 0) || (at_right && alien_dir[i] > 0)) {
          alien_dir[i] = -alien_dir[i];
          if (aliens & row_mask(kCannonRow)) ended = true;
          aliens = ((aliens << kSize) & kAll) | (aliens >> (kSize * (kSize - 1)));
        } else {
          aliens = roll_columns(aliens, alien_dir[i]);
        }
        if (test(aliens, kCannonRow, cannon)) ended = true;
      }
      // An enemy shot from the lowest alien of the nearest column holding one
      // (ties to the left), placed on that alien's own cell.
      if (alien_shot_timer[i] == 0) {
        alien_shot_timer[i] = enemy_shot_interval;
        for (int d = 0; d < kSize; ++d) {
          const int columns[2] = {cannon - d, cannon + d};
          bool shot = false;
          for (int k = 0; k < (d == 0 ? 1 : 2) && !shot; ++k) {
            const int x = columns[k];
            if (x < 0 || x >= kSize || (aliens & kColumnMasks[x]) == 0) continue;
            int lowest = kSize - 1;
            while (!test(aliens, lowest, x)) --lowest;
            enemy |= bit(lowest, x);
            shot = true;
          }
          if (shot) break;
        }
      }
      // Kills, only now, after all movement.
      const Board kills = aliens & friendly;
      aliens &= ~kills;
      friendly &= ~kills;
      reward[i] = count(kills);
      shot_timer[i] -= shot_timer[i] > 0;
      alien_move_timer[i] -= 1;
      alien_shot_timer[i] -= 1;
      if (aliens == 0) {  // a new wave; alien_dir and the move timer carry on
        if (enemy_move_interval[i] > enemy_move_interval_fastest && ramping) {
          enemy_move_interval[i] -= 1;
          ramp_index[i] += 1;
        }
        aliens = kWave;
      }
      pos[i] = static_cast<uint8_t>(cannon);
      store(aliens, &alien_map[2 * i]);
      store(friendly, &f_bullet_map[2 * i]);
      store(enemy, &e_bullet_map[2 * i]);
      terminated[i] = ended;
      observe(i, obs);
    }
  }

  // A cell's six channel bytes, by (alien, friendly bullet, enemy bullet) and
  // the wave's direction: one table load and one store a cell.
  static constexpr auto kCellBytes = [] {
    std::array<std::array<uint64_t, 8>, 2> table{};  // [moving right][bits]
    for (int right = 0; right < 2; ++right)
      for (int bits = 0; bits < 8; ++bits) {
        const uint64_t alien = bits & 1, friendly = (bits >> 1) & 1, enemy = (bits >> 2) & 1;
        table[right][bits] = alien << (8 * kAlien) | (alien & !right) << (8 * kAlienLeft) |
                             (alien & right) << (8 * kAlienRight) |
                             friendly << (8 * kFriendlyBullet) | enemy << (8 * kEnemyBullet);
      }
    return table;
  }();

  void observe(size_t i, uint8_t* all_obs) const {
    uint8_t* o = all_obs + i * kObsDim;
    // alien_dir is never 0: -1 selects the left channel, +1 the right one.
    const auto& bytes = kCellBytes[alien_dir[i] > 0];
    for (int word = 0; word < 2; ++word) {
      uint64_t aliens = alien_map[2 * i + word], friendly = f_bullet_map[2 * i + word],
               enemy = e_bullet_map[2 * i + word];
      const int first = 64 * word, last = word == 0 ? 64 : kCells;
      for (int k = first; k < last; ++k) {
        const uint64_t cell = bytes[(aliens & 1) | (friendly & 1) << 1 | (enemy & 1) << 2];
        aliens >>= 1;
        friendly >>= 1;
        enemy >>= 1;
        // Eight bytes stored, six meant: the next cell's store overwrites the
        // other two, and the last cell stores only its six.
        if (k + 1 < kCells)
          std::memcpy(o + k * kChannels, &cell, sizeof cell);
        else
          std::memcpy(o + k * kChannels, &cell, kChannels);
      }
    }
    o[(kCannonRow * kSize + pos[i]) * kChannels + kCannon] = 1;
  }
};

}  // namespace lockstep::envs::minatar
