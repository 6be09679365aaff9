#pragma once
// Sizes checked against the machine before anything is allocated: a config
// or argument that would need more memory than there is gets one clear error
// ("the rollout needs 93 GiB, this machine has 24 GiB") instead of bad_alloc
// or the OOM killer. Counts are multiplied in long double, so no product of
// user-given sizes can wrap.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace lockstep {

// Physical memory of this machine, in bytes.
uint64_t physical_memory_bytes();

class MemoryBudget {
 public:
  // `what` needs count1 x count2 x ... bytes.
  MemoryBudget& add(const std::string& what, std::initializer_list<long double> factors);
  long double total() const { return total_; }
  // InputError naming the largest parts when the total exceeds the machine's memory.
  void check(const std::string& subject) const;

 private:
  std::vector<std::pair<std::string, long double>> parts_;
  long double total_ = 0;
};

}  // namespace lockstep
