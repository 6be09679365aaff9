#include "engine/thread_pool.h"

#include <thread>

namespace lockstep {

static int resolve_threads(int threads) {
  if (threads > 0) return threads;
  const unsigned cores = std::thread::hardware_concurrency();
  return cores == 0 ? 1 : static_cast<int>(cores);
}

ThreadPool::ThreadPool(int threads)
    : threads_(resolve_threads(threads)),
      allow_more_threads_(
          static_cast<unsigned>(threads_) > std::thread::hardware_concurrency()
              ? std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                      static_cast<size_t>(threads_))
              : nullptr),
      arena_(threads_) {}

}  // namespace lockstep
