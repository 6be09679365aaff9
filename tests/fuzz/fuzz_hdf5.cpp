// libFuzzer target: the HDF5 run-file and checkpoint reader behind resume,
// verify, eval, export and inspect, on mutated real files (the seed corpus
// holds a small run's run.h5 and checkpoint, sealed). A mutated file fails
// its seal before libhdf5 parses it (libhdf5 1.10.8 crashes on some corrupted
// files: tests/data/bad/). The input is written to a temporary file, as HDF5
// opens files by name: one file a process, made by mkstemps in $TMPDIR (or
// /tmp), so never another's, and removed at exit.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "algos/ppo.h"
#include "engine/error.h"
#include "io/hdf5.h"
#include "runner/run_files.h"

namespace {

// The state buffers of the corpus run's config, to read a checkpoint into.
struct Target {
  lockstep::ThreadPool pool{1};
  std::unique_ptr<lockstep::algos::Ppo> ppo;
  Target() {
    lockstep::algos::PpoConfig c;
    c.env.env_id = "CartPole-v1";
    c.env.num_envs = 2;
    c.rollout_steps = 16;
    c.minibatches = 2;
    c.net.actor_hidden = {4};
    c.net.critic_hidden = {4};
    c.total_steps = 64;
    ppo = std::make_unique<lockstep::algos::Ppo>(c, pool);
  }
};

std::string input_file;  // made by the first input_path(), removed at exit

const std::string& input_path() {
  if (!input_file.empty()) return input_file;
  const char* dir = std::getenv("TMPDIR");
  const std::string name =
      std::string(dir != nullptr && *dir != '\0' ? dir : "/tmp") + "/lockstep-fuzz-hdf5-XXXXXX.h5";
  std::vector<char> buffer(name.begin(), name.end());
  buffer.push_back('\0');
  const int fd = mkstemps(buffer.data(), 3);
  if (fd < 0) {
    std::perror(name.c_str());
    std::abort();
  }
  close(fd);
  input_file = buffer.data();
  std::atexit([] { std::remove(input_file.c_str()); });
  return input_file;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Target target;
  const std::string& path = input_path();
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  } else {
    return 0;
  }
  try {
    const lockstep::io::H5Reader file(path);
    for (const auto& member : file.tree())
      if (member.kind == "dataset") file.dims(member.path);
    for (const char* name : {"kind", "config", "run_id", "updates", "steps", "algo"})
      if (file.has_attribute("", name)) file.attribute(name);
    if (lockstep::runner::file_kind(file) == "lockstep checkpoint")
      file.read("state", target.ppo->run().state_buffers());
    lockstep::runner::read_log(file);
  } catch (const lockstep::InputError&) {
  }
  return 0;
}
