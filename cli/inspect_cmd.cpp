// `lockstep inspect FILE`: a lockstep HDF5 file's attributes and datasets.
#include <cstdio>
#include <string>

#include "cli/commands.h"
#include "io/config.h"
#include "io/hdf5.h"

namespace lockstep::cli {

namespace {
void list_members(const io::H5Reader& f) {
  for (const auto& m : f.tree()) {
    const std::string name = m.path.substr(m.path.rfind('/') + 1);
    if (m.kind == "group") {
      std::printf("  %*s%s/\n", 2 * (m.depth + 1), "", name.c_str());
      continue;
    }
    if (m.kind != "dataset") {
      std::printf("  %*s%-28s (%s)\n", 2 * (m.depth + 1), "", name.c_str(), m.kind.c_str());
      continue;
    }
    std::string shape;
    for (uint64_t d : f.dims(m.path)) shape += (shape.empty() ? "" : " x ") + std::to_string(d);
    std::printf("  %*s%-28s [%s]\n", 2 * (m.depth + 1), "", name.c_str(), shape.c_str());
  }
}
}  // namespace

int inspect_command(const std::string& path) {
  const io::H5Reader f(path);
  const std::string kind = f.has_attribute("", "kind") ? f.attribute("kind") : "HDF5 file";
  std::printf("%s: %s\n", path.c_str(), kind.c_str());
  for (const char* name : {"lockstep_version", "git_commit", "isa", "fp_flags", "algo", "seed",
                           "threads", "update", "updates", "steps", "last_checkpoint"})
    if (f.has_attribute("", name)) std::printf("  %-16s %s\n", name, f.attribute(name).c_str());
  if (f.has("episodes/step"))
    std::printf("  %-16s %llu\n", "episodes",
                static_cast<unsigned long long>(f.dims("episodes/step")[0]));
  if (f.has_attribute("", "config")) {
    io::Config config = io::Config::parse(f.attribute("config"), path + " (stored config)");
    std::string env_id;
    uint64_t num_envs = 0, total_steps = 0;
    config.get("env_id", env_id);
    config.get("num_envs", num_envs);
    config.get("total_steps", total_steps);
    std::printf("  %-16s %s, %llu instances", "config", env_id.c_str(),
                static_cast<unsigned long long>(num_envs));
    if (total_steps) std::printf(", %llu steps", static_cast<unsigned long long>(total_steps));
    std::printf("\n");
  }
  std::printf("  datasets:\n");
  list_members(f);
  return 0;
}

}  // namespace lockstep::cli
