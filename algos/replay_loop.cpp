#include "algos/replay_loop.h"

#include "engine/error.h"

namespace lockstep::algos {

void validate_loop(const std::string& t, const ReplayLoopConfig& loop, uint64_t total_steps) {
  if (loop.batch_size > loop.buffer_size)
    throw InputError(t + ".batch_size: " + std::to_string(loop.batch_size) +
                     " is more than the replay holds (" + t + ".buffer_size " +
                     std::to_string(loop.buffer_size) + ")");
  if (loop.learning_starts >= total_steps)
    throw InputError(t + ".learning_starts: " + std::to_string(loop.learning_starts) +
                     " is not below total_steps " + std::to_string(total_steps) +
                     " (no update would run)");
}

}  // namespace lockstep::algos
