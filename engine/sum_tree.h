#pragma once
// The sum tree of prioritised replay: leaf k holds row k's priority, every
// inner node the sum of its two children, always recomputed as left + right
// from the children (never adjusted by a difference), so the tree is a pure
// function of its leaves: a tree restored from a checkpoint, or rebuilt from
// the same leaves, has the same bits, and rounding never drifts.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/state.h"

namespace lockstep {

class SumTree {
 public:
  explicit SumTree(size_t leaves) {
    while (width_ < leaves) width_ *= 2;
    nodes_.assign(2 * width_, 0.0);
  }
  size_t leaves() const { return width_; }
  double total() const { return nodes_[1]; }
  double leaf(size_t k) const { return nodes_[width_ + k]; }

  void set(size_t k, double priority) {
    size_t node = width_ + k;
    nodes_[node] = priority;
    for (node /= 2; node >= 1; node /= 2) nodes_[node] = nodes_[2 * node] + nodes_[2 * node + 1];
  }

  // The leaf whose prefix-sum interval holds `mass` (in [0, total())): from
  // the root, left when mass < left sum, else right with the left sum taken
  // off. A zero-priority subtree is never entered, even when rounding leaves
  // mass at the edge, so a leaf of priority 0 is never returned (unless all are).
  size_t find(double mass) const {
    size_t node = 1;
    while (node < width_) {
      const double left = nodes_[2 * node];
      const double right = nodes_[2 * node + 1];
      if ((mass < left && left > 0) || right <= 0) {
        node = 2 * node;
      } else {
        mass -= left;
        node = 2 * node + 1;
      }
    }
    return node - width_;
  }

  BufferView state(std::string name) { return view_of(std::move(name), nodes_, StatePart::Replay); }

 private:
  size_t width_ = 1;
  std::vector<double> nodes_;  // 1-based heap order; nodes_[0] unused
};

}  // namespace lockstep
