#pragma once
// The rules every file lockstep writes, replaces or deletes goes through:
// protected paths are refused before anything is read, every write goes to a
// temporary name unique to this process and is renamed into place, and a
// folder that a process writes is held under an advisory lock.
#include <filesystem>
#include <string>

namespace lockstep::io {

// InputError (naming `what`, e.g. "--out") when `path` is empty, is "/", the
// current directory or one of its ancestors, or $HOME, symlinks resolved.
// Nothing is read or written.
void refuse_protected(const std::filesystem::path& path, const std::string& what);

// "<path>.tmp-<pid>-<n>": beside `path`, unique to this process and call.
std::filesystem::path temporary_beside(const std::filesystem::path& path);
// A new, empty temporary file beside `path`, created exclusively (O_EXCL): the
// name is one no file had, so removing it later removes only what lockstep
// made. Returns its path; `fd` (if given) gets the open descriptor, which the
// caller closes; otherwise it is closed here.
std::filesystem::path create_temporary_beside(const std::filesystem::path& path, int* fd = nullptr);
// Is `name` a temporary name lockstep makes (".tmp-<pid>-<n>" at its end)?
// `pid` receives the process that made it.
bool is_temporary_name(const std::string& name, long* pid = nullptr);

// Writes `text` to a temporary beside `path`, flushes and renames it into place.
void write_file_atomic(const std::filesystem::path& path, const std::string& text);

// An exclusive advisory lock (flock) on `<folder>/lockstep.lock`, held until
// destruction or the process ends (the kernel drops it then, even after
// kill -9). A second process gets "<folder> is in use by process N".
class FolderLock {
 public:
  static constexpr const char* kFileName = "lockstep.lock";
  FolderLock() = default;
  explicit FolderLock(const std::filesystem::path& folder);  // InputError when held elsewhere
  ~FolderLock();
  FolderLock(FolderLock&& other) noexcept;
  FolderLock& operator=(FolderLock&& other) noexcept;
  bool held() const { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

}  // namespace lockstep::io
