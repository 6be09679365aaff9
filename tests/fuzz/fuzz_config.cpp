// libFuzzer target: the TOML config reader and a registered algorithm's validation behind
// `lockstep train`. Input: a config, and after a NUL byte one --set override.
// Anything but InputError escaping (or a crash, a leak, UB) is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "cli/train_cmd.h"
#include "engine/error.h"
#include "io/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const size_t nul = input.find('\0');
  const std::string text = input.substr(0, nul);
  try {
    lockstep::io::Config config = lockstep::io::Config::parse(text, "fuzz.toml");
    std::string algo;
    config.get("algo", algo);
    lockstep::cli::read_registered_config(config, algo);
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
