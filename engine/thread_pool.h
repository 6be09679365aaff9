#pragma once
// One oneTBB task_arena, and the one shard loop of lockstep.
//
// A shard is a fixed range of indices whose size comes from the caller's config,
// never from the thread count. Shards run in any order on any thread; each
// writes only its own outputs, and any reduction over shards is done afterwards
// in shard order. That is the whole determinism argument for parallel work.
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <cstddef>
#include <memory>

// ThreadSanitizer cannot see the synchronisation inside Debian's uninstrumented
// libtbb, so it would report the shard loop's hand-offs as races. Under TSan
// the loop states its two real happens-before edges: the caller's writes
// before the shards run, and the shards' writes before the loop returns.
#if defined(__SANITIZE_THREAD__)
extern "C" void __tsan_acquire(void* address);
extern "C" void __tsan_release(void* address);
#define LOCKSTEP_TSAN_ACQUIRE(address) __tsan_acquire(address)
#define LOCKSTEP_TSAN_RELEASE(address) __tsan_release(address)
#else
#define LOCKSTEP_TSAN_ACQUIRE(address) (void)(address)
#define LOCKSTEP_TSAN_RELEASE(address) (void)(address)
#endif

namespace lockstep {

class ThreadPool {
 public:
  // threads <= 0: all cores.
  explicit ThreadPool(int threads = 0);
  int threads() const { return threads_; }

  static size_t shard_count(size_t count, size_t shard_size) {
    return (count + shard_size - 1) / shard_size;
  }

  // Calls fn(shard_index, begin, end) for each shard of [0, count).
  template <class Fn>
  void for_each_shard(size_t count, size_t shard_size, Fn&& fn) {
    shard_size = std::max<size_t>(shard_size, 1);
    const size_t shards = shard_count(count, shard_size);
    auto run = [&](size_t s) { fn(s, s * shard_size, std::min(count, (s + 1) * shard_size)); };
    if (threads_ == 1 || shards <= 1) {
      for (size_t s = 0; s < shards; ++s) run(s);
      return;
    }
    int start = 0, finish = 0;  // addresses for the TSan annotations only
    LOCKSTEP_TSAN_RELEASE(&start);
    arena_.execute([&] {
      tbb::parallel_for(
          tbb::blocked_range<size_t>(0, shards, 1),
          [&](const tbb::blocked_range<size_t>& r) {
            LOCKSTEP_TSAN_ACQUIRE(&start);
            for (size_t s = r.begin(); s != r.end(); ++s) run(s);
            LOCKSTEP_TSAN_RELEASE(&finish);
          },
          tbb::simple_partitioner());
    });
    LOCKSTEP_TSAN_ACQUIRE(&finish);
  }

 private:
  int threads_;
  // More threads than cores (e.g. --threads 4 on 2 cores, to test that the bits
  // do not depend on it) needs TBB's worker limit raised.
  std::unique_ptr<tbb::global_control> allow_more_threads_;
  tbb::task_arena arena_;
};

}  // namespace lockstep
