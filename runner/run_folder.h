#pragma once
// What lockstep may replace or delete, and how: a run folder whose run.h5 is
// of kind "lockstep run" and that holds nothing but lockstep's own files, a
// dataset it exported (its HDF5 file of kind "lockstep dataset"), a summary
// it wrote. Anything else is refused with one line naming the first entry
// that is not lockstep's, --force or not.
#include <filesystem>
#include <functional>
#include <string>

#include "io/paths.h"

namespace lockstep::runner {

// InputError naming the first entry of `dir` that lockstep did not write (or
// the missing run.h5); returns when the whole folder is a lockstep run's.
void require_lockstep_run(const std::filesystem::path& dir);
// The same for an exported Minari dataset folder (<root>/<namespace>/<name>-vN).
void require_lockstep_dataset_folder(const std::filesystem::path& dir);
// An existing file lockstep may replace: an HDF5 file of kind `kind`
// ("lockstep dataset"), or a JSON summary it wrote (kind "lockstep summary").
void require_replaceable_file(const std::filesystem::path& file, const std::string& kind,
                              const std::string& what);

// Removes the temporaries a crashed writer left in a folder this process
// holds the lock of (only names lockstep makes, of processes that are gone).
void remove_stale_temporaries(const std::filesystem::path& dir);

// A folder being written. A new one is created (it must not exist); with
// `replace`, an existing one must pass `require_owned`, the new content goes
// to a temporary folder beside it, and commit() swaps the two and deletes the
// old one, so a failed new run leaves the old one as it was. With `lock`, the
// folder (and the one it replaces) is locked for this process's life.
class OutputFolder {
 public:
  OutputFolder(std::filesystem::path final_path, bool replace, bool lock,
               const std::function<void(const std::filesystem::path&)>& require_owned);
  ~OutputFolder();  // without commit(): a replacement's new folder is removed
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  const std::filesystem::path& path() const { return writing_; }  // where to write
  const std::filesystem::path& final_path() const { return final_; }
  bool replacing() const { return writing_ != final_; }
  void commit();

 private:
  std::filesystem::path final_, writing_;
  std::function<void(const std::filesystem::path&)> require_owned_;
  io::FolderLock old_lock_, lock_;
  bool committed_ = false;
};

}  // namespace lockstep::runner
