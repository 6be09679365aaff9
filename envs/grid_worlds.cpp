#include "envs/grid_worlds.h"

#include <string>

#include "engine/error.h"

namespace lockstep::envs {

CliffWalking::CliffWalking(const VectorEnvOptions& options) {
  if (options.physics == Physics::Fast)
    throw InputError("CliffWalking-v1 has no fast physics; use exact");
}

BookGrid::BookGrid(const VectorEnvOptions& options, bool with_cliff,
                   const std::vector<GridMove>& obstacles)
    : cliff(with_cliff), blocked(num_cells, 0) {
  if (options.physics == Physics::Fast)
    throw InputError("the book's grid worlds have no fast physics; use exact");
  for (const GridMove& cell : obstacles) {
    if (cell.row < 0 || cell.row >= nrows || cell.col < 0 || cell.col >= ncols)
      throw InputError("obstacle (x=" + std::to_string(cell.col) +
                       ", y=" + std::to_string(cell.row) + ") is outside the " +
                       std::to_string(ncols) + "x" + std::to_string(nrows) + " grid");
    blocked[cell.row * ncols + cell.col] = 1;
  }
}

}  // namespace lockstep::envs
