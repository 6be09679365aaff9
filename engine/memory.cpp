#include "engine/memory.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

#include "engine/error.h"

namespace lockstep {
namespace {

std::string gib(long double bytes) {
  char text[48];
  if (bytes >= 1e18L)
    std::snprintf(text, sizeof text, "%.3Lg GiB", bytes / (1024.0L * 1024 * 1024));
  else
    std::snprintf(text, sizeof text, "%.1Lf GiB", bytes / (1024.0L * 1024 * 1024));
  return text;
}

}  // namespace

uint64_t physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), size = ::sysconf(_SC_PAGE_SIZE);
  return pages > 0 && size > 0 ? static_cast<uint64_t>(pages) * static_cast<uint64_t>(size)
                               : UINT64_MAX;
}

MemoryBudget& MemoryBudget::add(const std::string& what,
                                std::initializer_list<long double> factors) {
  long double bytes = 1;
  for (long double f : factors) bytes *= f;
  parts_.emplace_back(what, bytes);
  total_ += bytes;
  return *this;
}

void MemoryBudget::check(const std::string& subject) const {
  const long double have = static_cast<long double>(physical_memory_bytes());
  if (total_ <= have) return;
  auto parts = parts_;
  std::sort(parts.begin(), parts.end(),
            [](const auto& a, const auto& b) { return a.second > b.second; });
  std::string detail;
  for (size_t k = 0; k < parts.size() && k < 2; ++k)
    detail += (k ? ", " : "") + parts[k].first + " " + gib(parts[k].second);
  throw InputError(subject + " needs about " + gib(total_) + " (" + detail +
                   "); this machine has " + gib(have));
}

}  // namespace lockstep
