#pragma once
// Grid worlds of the tabular chapter: Gymnasium's CliffWalking-v1 and the
// book's cliff walk and grid world. Integer state per instance: the cell
// s = row * 12 + col. Actions 0 north (up), 1 east, 2 south, 3 west.
#include <array>
#include <cstdint>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/vector_env.h"

namespace lockstep::envs {

struct GridMove {
  int row, col;
};
inline constexpr std::array<GridMove, 4> kGridMoves = {{{-1, 0}, {0, 1}, {1, 0}, {0, -1}}};

// What every grid world shares: the cell of each instance (the observation),
// 4 moves, and the start cell 36 (row 3, column 0) in both layouts.
struct GridCells {
  static constexpr int ncols = 12, start = 36;
  using Action = int32_t;
  static constexpr size_t kObsDim = 1;
  static constexpr size_t kActionDim = 1;
  static constexpr int32_t kNumActions = 4;
  static constexpr const char* kActionColumn = "action";
  static constexpr const char* kObsNames[kObsDim] = {"s"};

  SoaArray<int32_t> s;

  void resize(size_t n) { s.assign(n, start); }
  template <class V>
  void visit_state(V&& visit) {
    visit("s", s);
  }
  void reset(size_t i, RngStream&, float* obs) {
    s[i] = start;
    obs[i] = static_cast<float>(start);
  }
};

// Gymnasium's CliffWalking-v1 (toy_text/cliffwalking.py, is_slippery=False):
// 4 x 12, start 36 = (3, 0), goal 47 = (3, 11), cliff row 3 columns 1-10.
// Entering the cliff sends the agent back to the start with -100 and does not
// end the episode; every other move gives -1; the goal terminates. Moves off
// the grid are clamped. No time limit.
struct CliffWalking : GridCells {
  static constexpr int nrows = 4, goal = 47;

  explicit CliffWalking(const VectorEnvOptions& options);
  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    for (size_t i = begin; i < end; ++i) {
      const int row = s[i] / ncols, col = s[i] % ncols;
      const int r = std::min(std::max(row + kGridMoves[action[i]].row, 0), nrows - 1);
      const int c = std::min(std::max(col + kGridMoves[action[i]].col, 0), ncols - 1);
      const bool cliff = r == nrows - 1 && c >= 1 && c <= ncols - 2;
      s[i] = cliff ? start : r * ncols + c;
      reward[i] = cliff ? -100.0 : -1.0;
      terminated[i] = s[i] == goal;
      obs[i] = static_cast<float>(s[i]);
    }
  }
};

// The book's worlds: a 3 x 12 grid (rows 0-2) plus a row 3 south of it that
// holds the start (col 0) and the goal (col 11), both outside the grid. In the
// cliff walk the other cells of row 3 are the cliff: entering one ends the
// episode with -100. In the grid world they do not exist (moving there keeps
// the agent in place), and obstacle cells bounce the agent back. Every other
// move, the one into the goal included, gives -1; moving off the left, top or
// right border keeps the agent in place. The start is left by moving north and
// is never re-entered: as in the book's code, south from the bottom-left cell
// falls into the cliff in the cliff walk (all of row 3 but the goal is cliff
// from inside the grid) and keeps the agent in place in the grid world.
struct BookGrid : GridCells {
  static constexpr int nrows = 3;
  static constexpr int goal = nrows * ncols + ncols - 1;
  static constexpr int before_goal = goal - ncols;  // the bottom-right cell: south enters the goal
  static constexpr int num_cells = (nrows + 1) * ncols;
  static_assert(start == nrows * ncols + 0, "the start is south of the bottom-left cell");

  bool cliff;                    // cliff walk (true) or grid world (false)
  std::vector<uint8_t> blocked;  // per cell: an obstacle (grid world)

  BookGrid(const VectorEnvOptions& options, bool with_cliff,
           const std::vector<GridMove>& obstacles);
  void step(size_t begin, size_t end, const Action* action, float* obs, double* reward,
            uint8_t* terminated) {
    for (size_t i = begin; i < end; ++i) {
      const int row = s[i] / ncols, col = s[i] % ncols;
      int r = row + kGridMoves[action[i]].row, c = col + kGridMoves[action[i]].col;
      bool stay = r < 0 || c < 0 || c >= ncols || r > nrows;  // off the border
      bool fell = false;
      if (!stay && r == nrows && c != ncols - 1) {  // row 3 but the goal
        if (cliff)
          fell = true;
        else
          stay = true;
      }
      if (!stay && !fell && r < nrows && blocked[r * ncols + c])
        stay = true;  // bounce off an obstacle
      if (stay) {
        r = row;
        c = col;
      }
      s[i] = fell ? start : r * ncols + c;
      reward[i] = fell ? -100.0 : -1.0;
      terminated[i] = fell || s[i] == goal;
      obs[i] = static_cast<float>(s[i]);
    }
  }
};

struct BookCliffWalking : BookGrid {
  explicit BookCliffWalking(const VectorEnvOptions& options) : BookGrid(options, true, {}) {}
};
struct BookGridWorld : BookGrid {
  // (x, y) = (4, 1), (4, 2), (8, 0), (8, 1): x = column, y = row from the top.
  explicit BookGridWorld(const VectorEnvOptions& options)
      : BookGrid(options, false, layout(options)) {}
  static std::vector<GridMove> layout(const VectorEnvOptions& options) {
    if (options.obstacles.empty()) return {{1, 4}, {2, 4}, {0, 8}, {1, 8}};
    std::vector<GridMove> cells;
    for (const auto& [x, y] : options.obstacles) cells.push_back({y, x});
    return cells;
  }
};

}  // namespace lockstep::envs
