// libFuzzer target: the CSV reader and the golden-transition replay behind
// `lockstep envcheck` (CartPole-v1, and CliffWalking-v1 for integer states).
#include <cstddef>
#include <cstdint>
#include <string>

#include "engine/error.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"
#include "io/csv.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static lockstep::ThreadPool pool(1);
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const lockstep::ColumnTable table = lockstep::io::parse_csv(text, "fuzz.csv");
    const bool grid = size % 2 == 1;  // either env from the same bytes, one byte apart
    if (table.rows() <= 4096)
      lockstep::envs::replay_transitions(grid ? "CliffWalking-v1" : "CartPole-v1", table, {}, pool,
                                         {});
  } catch (const lockstep::InputError&) {
  }
  return 0;
}
