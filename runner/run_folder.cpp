#include "runner/run_folder.h"

#include <signal.h>
#include <sys/stat.h>

#include <cerrno>
#include <fstream>
#include <iostream>
#include <optional>
#include <system_error>
#include <vector>

#include "engine/error.h"
#include "io/hdf5.h"
#include "runner/run_files.h"

namespace lockstep::runner {
namespace fs = std::filesystem;
namespace {

bool is_file(const fs::directory_entry& e) {
  return fs::is_regular_file(e.symlink_status());  // a link is never lockstep's
}
// An entry a concurrent writer renamed or removed while the folder was read:
// what is gone cannot be deleted, so it does not count against the folder.
bool vanished(const fs::directory_entry& e) {
  std::error_code error;
  return !fs::exists(fs::symlink_status(e.path(), error));
}
bool is_folder(const fs::directory_entry& e) {
  return fs::is_directory(e.symlink_status());
}

// An entry as it was listed: its path and which file it was (device, inode
// and, for anything but a folder, the time its inode last changed, so that a
// new file reusing a freed inode number does not pass for the listed one).
struct ListedEntry {
  fs::path path;
  struct stat identity;
};

bool same_file(const struct stat& a, const struct stat& b) {
  if (a.st_dev != b.st_dev || a.st_ino != b.st_ino || S_ISDIR(a.st_mode) != S_ISDIR(b.st_mode))
    return false;
  // A folder's change time moves as its entries are removed; its inode is enough.
  return S_ISDIR(a.st_mode) ||
         (a.st_ctim.tv_sec == b.st_ctim.tv_sec && a.st_ctim.tv_nsec == b.st_ctim.tv_nsec);
}

// Every entry under `dir`, links not followed, parents before children.
std::vector<ListedEntry> list_tree(const fs::path& dir) {
  std::vector<ListedEntry> entries;
  std::error_code error;
  for (fs::recursive_directory_iterator it(dir, error), end; !error && it != end;
       it.increment(error)) {
    ListedEntry entry{it->path(), {}};
    if (::lstat(entry.path.c_str(), &entry.identity) == 0) entries.push_back(std::move(entry));
  }
  return entries;
}

// Removes exactly the listed entries and then `dir`, children before parents;
// an entry that is no longer the file listed under its name (replaced since)
// stays, and so does a folder that still holds anything (an entry that
// arrived after the list was made), with what it holds. Returns whether
// `dir` is gone. (Between an entry's check and its removal there is no
// window a caller can widen: POSIX has no unlink-if-same-inode.)
bool remove_listed(const fs::path& dir, const std::vector<ListedEntry>& entries) {
  std::error_code error;
  for (auto it = entries.rbegin(); it != entries.rend(); ++it) {
    struct stat now;
    if (::lstat(it->path.c_str(), &now) != 0 || !same_file(it->identity, now)) continue;
    fs::remove(it->path, error);  // a folder only when empty: remove() never recurses
  }
  fs::remove(dir, error);
  return !fs::exists(fs::symlink_status(dir, error));
}

// The root "kind" attribute of an HDF5 file, or nothing when it is not one.
std::optional<std::string> hdf5_kind(const fs::path& file) {
  try {
    const io::H5Reader f(file.string());
    if (!f.has_attribute("", "kind")) return std::string();
    return f.attribute("kind");
  } catch (const InputError&) {
    return std::nullopt;
  }
}

bool is_lockstep_hdf5(const fs::path& file, const std::string& kind) {
  const auto k = hdf5_kind(file);
  return k && *k == kind;
}

bool is_lockstep_summary(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  const std::string prefix = "{\"kind\": \"lockstep summary\"";
  std::string head(prefix.size(), '\0');
  return in.read(head.data(), static_cast<std::streamsize>(head.size())) && head == prefix;
}

[[noreturn]] void foreign(const fs::path& entry, const fs::path& owner, const std::string& what) {
  throw InputError(owner.string() + ": holds " + entry.string() +
                   ", which lockstep did not write; it replaces or deletes only " + what +
                   " made of its own files (move that entry out first)");
}

// An exported dataset tree (datasets/ of a run, or a Minari dataset folder):
// lockstep datasets (HDF5 of kind "lockstep dataset"), the metadata.json beside
// one, temporaries, and the folders that hold them.
void require_dataset_tree(const fs::path& dir, const fs::path& owner, const std::string& what) {
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (vanished(e)) continue;
    if (is_folder(e)) {
      require_dataset_tree(e.path(), owner, what);
      continue;
    }
    if (!is_file(e)) foreign(e.path(), owner, what);
    if (io::is_temporary_name(name)) continue;
    if (name == "metadata.json" && is_lockstep_hdf5(dir / "main_data.hdf5", "lockstep dataset"))
      continue;
    if (e.path().extension() == ".hdf5" && is_lockstep_hdf5(e.path(), "lockstep dataset")) continue;
    foreign(e.path(), owner, what);
  }
}

bool numbered(const std::string& name, const std::string& prefix, const std::string& suffix) {
  if (name.size() <= prefix.size() + suffix.size() || name.rfind(prefix, 0) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return false;
  const std::string digits =
      name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  return digits.find_first_not_of("0123456789") == std::string::npos;
}

}  // namespace

void require_lockstep_run(const fs::path& dir) {
  const std::string what = "run folders";
  if (!fs::is_directory(fs::symlink_status(dir)))
    throw InputError(dir.string() + ": not a run folder (not a folder)");
  if (!is_lockstep_hdf5(dir / "run.h5", "lockstep run"))
    throw InputError(dir.string() + ": not a lockstep run folder (no run.h5 of kind \"lockstep " +
                     "run\"); lockstep replaces or deletes only " + what + " it wrote");
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (is_folder(e) && name == "checkpoints") {
      for (const auto& c : fs::directory_iterator(e.path())) {
        const std::string file = c.path().filename().string();
        if (vanished(c)) continue;
        if (is_file(c) &&
            (io::is_temporary_name(file) ||
             (numbered(file, "step_", ".h5") &&
              is_lockstep_hdf5(c.path(), "lockstep checkpoint")) ||
             (ring_segment_range(file) && is_lockstep_hdf5(c.path(), "lockstep replay rows"))))
          continue;
        foreign(c.path(), dir, what);
      }
      continue;
    }
    if (is_folder(e) && name == "datasets") {
      require_dataset_tree(e.path(), dir, what);
      continue;
    }
    if (vanished(e)) continue;
    const bool own = name == "run.h5" || name == "config.toml" || name == "values.csv" ||
                     name == "paths.json" || name == io::FolderLock::kFileName ||
                     (name == "summary.json" && is_lockstep_summary(e.path())) ||
                     numbered(name, "q_agent", ".png") || numbered(name, "path_agent", ".png") ||
                     io::is_temporary_name(name);
    if (!is_file(e) || !own) foreign(e.path(), dir, what);
  }
}

void require_lockstep_dataset_folder(const fs::path& dir) {
  if (!fs::is_directory(fs::symlink_status(dir)))
    throw InputError(dir.string() + ": exists and is not a dataset folder");
  if (!is_lockstep_hdf5(dir / "data" / "main_data.hdf5", "lockstep dataset"))
    throw InputError(dir.string() + ": exists and is not a dataset lockstep exported (no " +
                     "data/main_data.hdf5 of kind \"lockstep dataset\"); lockstep replaces only " +
                     "datasets it wrote");
  require_dataset_tree(dir, dir, "datasets");
}

void require_replaceable_file(const fs::path& file, const std::string& kind,
                              const std::string& what) {
  const auto status = fs::symlink_status(file);
  if (!fs::exists(status)) return;
  const bool own =
      fs::is_regular_file(status) &&
      (kind == "lockstep summary" ? is_lockstep_summary(file) : is_lockstep_hdf5(file, kind));
  if (!own)
    throw InputError(what + " '" + file.string() + "' exists and is not a " + kind +
                     " file lockstep wrote; lockstep replaces only its own files");
}

void remove_stale_temporaries(const fs::path& dir) {
  // Only temporaries of the files a session writes there (run.h5,
  // config.toml, summary.json; checkpoints/step_N.h5 and
  // replay_rows_A_B.h5), whose process is gone.
  auto sweep = [](const fs::path& folder, bool checkpoints) {
    std::error_code error;
    for (const auto& e : fs::directory_iterator(folder, error)) {
      const std::string name = e.path().filename().string();
      long pid = 0;
      if (!is_file(e) || !io::is_temporary_name(name, &pid)) continue;
      const std::string base = name.substr(0, name.rfind(".tmp-"));
      const bool ours = checkpoints
                            ? numbered(base, "step_", ".h5") || ring_segment_range(base)
                            : base == "run.h5" || base == "config.toml" || base == "summary.json";
      if (!ours) continue;
      if (pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM))
        continue;                   // its writer still runs
      fs::remove(e.path(), error);  // a temporary lockstep made, whose process is gone
    }
  };
  sweep(dir, false);
  if (fs::is_directory(dir / "checkpoints")) sweep(dir / "checkpoints", true);
}

OutputFolder::OutputFolder(fs::path final_path, bool replace, bool lock,
                           const std::function<void(const fs::path&)>& require_owned)
    : final_(std::move(final_path)), writing_(final_), require_owned_(require_owned) {
  const auto status = fs::symlink_status(final_);
  if (fs::exists(status)) {
    if (!replace)
      throw InputError(final_.string() +
                       ": already exists (resume it with `lockstep resume`, or pass --force to "
                       "replace it)");
    require_owned_(final_);  // before the lock: no lock file goes into a folder not lockstep's
    if (lock) {
      old_lock_ = io::FolderLock(final_);
      require_owned_(final_);  // again, now that no other lockstep process writes it
    }
    writing_ = io::temporary_beside(final_);
  }
  std::error_code error;
  if (writing_.has_parent_path()) fs::create_directories(writing_.parent_path(), error);
  if (!fs::create_directory(writing_, error)) {
    if (error)
      throw InputError(writing_.string() + ": cannot create the folder: " + error.message());
    throw InputError(writing_.string() + ": already exists (another process made it meanwhile)");
  }
  if (lock) lock_ = io::FolderLock(writing_);
}

OutputFolder::~OutputFolder() {
  if (committed_ || !replacing()) return;
  std::error_code error;
  fs::remove_all(writing_, error);  // the temporary folder this object created
}

void OutputFolder::commit() {
  if (committed_) return;
  committed_ = true;
  if (!replacing()) return;
  // Checked again: the folder may have changed since it was claimed. The new
  // one is kept where it is when the old one cannot be replaced.
  try {
    require_owned_(final_);
  } catch (const InputError& e) {
    throw InputError(std::string(e.what()) + "; the new run is in " + writing_.string());
  }
  const fs::path old = io::temporary_beside(final_);
  std::error_code error;
  fs::rename(final_, old, error);
  if (error)
    throw InputError(final_.string() + ": cannot move the old folder aside: " + error.message() +
                     " (the new one is in " + writing_.string() + ")");
  // Once more where no one writing by the old name can reach it: a file that
  // arrived between the check above and the move is in `old` now, and the
  // old folder goes back to its name with it. What is deleted at the end is
  // what was listed here, before that check: a file that arrives later (a
  // program whose working directory is inside) is not on the list and stays.
  const std::vector<ListedEntry> listed = list_tree(old);
  try {
    require_owned_(old);
  } catch (const InputError& e) {
    std::error_code back;
    fs::rename(old, final_, back);
    throw InputError(final_.string() + ": changed while the new run was moved in (" + e.what() +
                     "); the old folder is kept" + (back ? " in " + old.string() : std::string()) +
                     ", the new run is in " + writing_.string());
  }
  fs::rename(writing_, final_, error);
  if (error) {
    std::error_code ignored;
    fs::rename(old, final_, ignored);
    throw InputError(final_.string() + ": cannot move the new folder into place: " +
                     error.message() + " (it is in " + writing_.string() + ")");
  }
  writing_ = final_;
  // Proven lockstep's by require_owned_ above, and locked by us.
  if (!remove_listed(old, listed))
    std::cerr << "lockstep: kept " << old.string() << " (the folder " << final_.string()
              << " replaced): it still holds entries, which arrived after it was checked or "
                 "could not be removed\n";
}

}  // namespace lockstep::runner
