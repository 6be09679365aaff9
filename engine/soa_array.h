#pragma once
// The per-instance arrays that shards on different threads write side by side.
//
// Each array owns whole 4 KiB pages: it starts on a page boundary and its
// allocation is rounded up to whole pages, so no other array or heap object
// shares a page with it. The reason is the hardware prefetcher, which runs
// ahead of a stream but stays within a page. When arrays are packed back to
// back, the core that steps the last shard of one array prefetches the first
// lines of the next. Another core owns those lines, writes them in the next
// step, and has to fetch them back first. On the 2-vCPU VM of bench/RESULTS.md
// the first shard of each thread's range took 17-24k cycles against 10k for
// the others, and two-thread CartPole ran 11-18% slower overall.
//
// Page boundaries inside an array (between the shards of two threads) are left
// as they are: padding every shard would break the contiguous [N][dim] layout
// that learners and datasets read.
#include <cstddef>
#include <new>
#include <vector>

namespace lockstep {

template <class T>
struct PageAlignedAllocator {
  using value_type = T;
  static constexpr size_t kPage = 4096;

  PageAlignedAllocator() = default;
  template <class U>
  PageAlignedAllocator(const PageAlignedAllocator<U>&) noexcept {}

  T* allocate(size_t n) {
    if (n > (static_cast<size_t>(-1) - kPage) / sizeof(T)) throw std::bad_array_new_length();
    return static_cast<T*>(::operator new (bytes(n), std::align_val_t{kPage}));
  }
  void deallocate(T* p, size_t) noexcept {
    // The unsized form: clang declares sized deallocation only with -fsized-deallocation.
    ::operator delete (p, std::align_val_t{kPage});
  }

  template <class U>
  bool operator==(const PageAlignedAllocator<U>&) const noexcept {
    return true;
  }

 private:
  static size_t bytes(size_t n) { return (n * sizeof(T) + kPage - 1) / kPage * kPage; }
};

// One value (or one row of values) per instance.
template <class T>
using SoaArray = std::vector<T, PageAlignedAllocator<T>>;

}  // namespace lockstep
