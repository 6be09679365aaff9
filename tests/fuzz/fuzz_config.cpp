// libFuzzer target: the TOML config reader and a registered algorithm's validation behind
// `lockstep train`. Input: a config, and after a NUL byte one --set override.
// Anything but InputError escaping (or a crash, a leak, UB) is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "engine/error.h"
#include "io/config.h"
#include "runner/session.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const size_t nul = input.find('\0');
  const std::string text = input.substr(0, nul);
  try {
    lockstep::io::Config config = lockstep::io::Config::parse(text, "fuzz.toml");
    const std::string algo = lockstep::runner::read_algo(config);
    lockstep::runner::read_algorithm_config(config, algo);
  } catch (const lockstep::InputError&) {
  }
  if (nul != std::string::npos) {
    try {
      lockstep::io::Config config =
          lockstep::io::Config::parse(text, "fuzz.toml", {input.substr(nul + 1)});
      config.resolved();
    } catch (const lockstep::InputError&) {
    }
  }
  return 0;
}
