#pragma once
// A trajectory store: one field of every instance's history, each lane
// (instance) a contiguous run of rows, all lanes in one block of memory. The
// dataset export collects its rollouts into these.
#include <sys/mman.h>

#include <algorithm>
#include <cstdlib>
#include <new>
#include <utility>
#include <vector>

namespace lockstep {

// One field of every instance's history: lane i's rows are contiguous (an
// episode is one range of them), all lanes live in one block of memory backed
// by 2 MiB pages where the kernel offers them (madvise), which turns tens of
// thousands of first-touch page faults into a few dozen.
template <class T>
class LaneColumn {
 public:
  LaneColumn() = default;
  LaneColumn(size_t lanes, size_t width, size_t rows)
      : lanes_(lanes), width_(width), rows_(lanes, 0) {
    allocate(std::max<size_t>(rows, 16));
  }
  LaneColumn(LaneColumn&& o) noexcept { *this = std::move(o); }
  LaneColumn& operator=(LaneColumn&& o) noexcept {
    std::swap(lanes_, o.lanes_);
    std::swap(width_, o.width_);
    std::swap(capacity_, o.capacity_);
    std::swap(data_, o.data_);
    rows_.swap(o.rows_);
    return *this;
  }
  ~LaneColumn() { std::free(data_); }

  // Every lane gets one row a step, so room is made for all at once, before
  // the step's pushes (which then touch only their own lane: shards may run
  // them in parallel).
  void make_room() {
    if (!rows_.empty() && rows_[0] == capacity_) grow();  // an unused column has no lanes
  }
  void push(size_t lane, const T* row) {
    T* to = data_ + (lane * capacity_ + rows_[lane]++) * width_;
    for (size_t k = 0; k < width_; ++k) to[k] = row[k];  // a few values: no memmove call
  }
  void push(size_t lane, T value) { data_[lane * capacity_ + rows_[lane]++] = value; }
  const T* lane(size_t i) const { return data_ + i * capacity_ * width_; }
  size_t width() const { return width_; }
  bool full() const { return !rows_.empty() && rows_[0] == capacity_; }  // the next step grows it
  long double bytes() const {
    return static_cast<long double>(lanes_) * capacity_ * width_ * sizeof(T);
  }

 private:
  void allocate(size_t capacity) {
    constexpr size_t kHuge = size_t{1} << 21;
    const size_t bytes = (lanes_ * capacity * width_ * sizeof(T) + kHuge - 1) / kHuge * kHuge;
    T* data = static_cast<T*>(std::aligned_alloc(kHuge, bytes));
    if (!data) throw std::bad_alloc();
    madvise(data, bytes, MADV_HUGEPAGE);
    for (size_t i = 0; data_ && i < lanes_; ++i)  // grow: each lane's rows so far
      std::copy(lane(i), lane(i) + rows_[i] * width_, data + i * capacity * width_);
    std::free(data_);
    data_ = data;
    capacity_ = capacity;
  }
  void grow() { allocate(2 * capacity_); }

  size_t lanes_ = 0, width_ = 1, capacity_ = 0;
  T* data_ = nullptr;
  std::vector<size_t> rows_;
};

}  // namespace lockstep
