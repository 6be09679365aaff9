#include "io/paths.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <system_error>
#include <utility>

#include "engine/error.h"

namespace lockstep::io {
namespace fs = std::filesystem;
namespace {

// The path with every symlink in it resolved (it need not exist).
fs::path resolved(const fs::path& path) {
  std::error_code error;
  fs::path p = fs::weakly_canonical(fs::absolute(path, error), error);
  if (error) throw InputError(path.string() + ": cannot resolve the path: " + error.message());
  return p.lexically_normal();
}

// Is `ancestor` the same as `path` or one of its parents (component by component)?
bool contains(const fs::path& ancestor, const fs::path& path) {
  auto a = ancestor.begin(), p = path.begin();
  for (; a != ancestor.end(); ++a, ++p) {
    if (a->empty()) continue;  // the trailing "" of "dir/"
    if (p == path.end() || *a != *p) return false;
  }
  return true;
}

}  // namespace

void refuse_protected(const fs::path& path, const std::string& what) {
  if (path.empty()) throw InputError(what + ": the path is empty");
  const fs::path target = resolved(path);
  // Built by appends: GCC 12 warns falsely (-Wrestrict) on "'" + string + "'".
  std::string shown = what;
  shown.append(" '").append(path.string()).append("'");
  if (target == target.root_path())
    throw InputError(shown + " is the root folder; lockstep never writes over it");
  std::error_code error;
  const fs::path cwd = fs::current_path(error);
  if (!error && contains(target, resolved(cwd)))
    throw InputError(shown +
                     " is the current folder or one of its parents; name a folder inside it");
  if (const char* home = std::getenv("HOME"); home && *home && resolved(home) == target)
    throw InputError(shown + " is the home folder ($HOME); name a folder inside it");
}

fs::path temporary_beside(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  return path.string() + ".tmp-" + std::to_string(::getpid()) + "-" +
         std::to_string(counter.fetch_add(1));
}

bool is_temporary_name(const std::string& name, long* pid) {
  const size_t at = name.rfind(".tmp-");
  if (at == std::string::npos) return false;
  const std::string tail = name.substr(at + 5);
  const size_t dash = tail.find('-');
  if (dash == 0 || dash == std::string::npos || dash + 1 == tail.size()) return false;
  if (tail.find_first_not_of("0123456789-") != std::string::npos ||
      tail.find('-', dash + 1) != std::string::npos)
    return false;
  if (pid) *pid = std::strtol(tail.substr(0, dash).c_str(), nullptr, 10);
  return true;
}

fs::path create_temporary_beside(const fs::path& path, int* fd_out) {
  // A name can exist already only if a process with this pid left it behind:
  // then take the next one, never that file.
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const fs::path tmp = temporary_beside(path);
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      if (fd_out)
        *fd_out = fd;
      else
        ::close(fd);
      return tmp;
    }
    if (errno != EEXIST)
      throw InputError(tmp.string() + ": cannot create (" + std::strerror(errno) +
                       "; is the folder writable?)");
  }
  throw InputError(path.string() + ": no free temporary name beside it");
}

void write_file_atomic(const fs::path& path, const std::string& text) {
  int fd = -1;
  const fs::path tmp = create_temporary_beside(path, &fd);
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n <= 0) break;
    written += static_cast<size_t>(n);
  }
  const bool ok = written == text.size() && ::close(fd) == 0;
  if (!ok) {
    std::error_code ignored;
    fs::remove(tmp, ignored);  // the temporary created above
    throw InputError(path.string() + ": cannot write (disk full, or the folder not writable?)");
  }
  std::error_code error;
  fs::rename(tmp, path, error);
  if (error) {
    fs::remove(tmp, error);  // the temporary created above
    throw InputError(path.string() + ": cannot rename the written file into place");
  }
}

FolderLock::FolderLock(const fs::path& folder) {
  const fs::path file = folder / kFileName;
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw InputError(folder.string() + ": cannot open its lock file: " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    // The holder writes its pid just after taking the lock: wait a little for it.
    long pid = 0;
    for (int attempt = 0; attempt < 50 && pid <= 0; ++attempt) {
      char text[32] = {};
      if (::pread(fd_, text, sizeof text - 1, 0) > 0) pid = std::strtol(text, nullptr, 10);
      if (pid <= 0) ::usleep(2000);
    }
    ::close(fd_);
    fd_ = -1;
    throw InputError(folder.string() + " is in use by " +
                     (pid > 0 ? "process " + std::to_string(pid) : std::string("another process")));
  }
  // Fixed width, written over the previous holder's in one call: a reader sees
  // one whole pid or the other, never an empty file (but the very first time).
  char pid[16];
  std::snprintf(pid, sizeof pid, "%10ld\n", static_cast<long>(::getpid()));
  if (::pwrite(fd_, pid, 11, 0) != 11) {
    // The lock holds without the pid; only the message of a second process is poorer.
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // closing drops the lock
}

FolderLock::FolderLock(FolderLock&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
FolderLock& FolderLock::operator=(FolderLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
  }
  return *this;
}

}  // namespace lockstep::io
