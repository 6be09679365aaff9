// The path rules of io/paths.h, on paths that are only looked at: nothing
// here creates, replaces or deletes anything outside a temporary folder.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "engine/error.h"
#include "io/paths.h"
#include "runner/run_folder.h"

namespace lockstep {
namespace {
namespace fs = std::filesystem;

TEST(Paths, RootCurrentFolderItsParentsAndHomeAreRefused) {
  for (const char* root : {"/", "//", "/.", "/tmp/..", "/usr/../"})
    EXPECT_THROW(io::refuse_protected(root, "--out"), InputError) << root;
  EXPECT_THROW(io::refuse_protected("", "--out"), InputError);
  EXPECT_THROW(io::refuse_protected(".", "--out"), InputError);
  EXPECT_THROW(io::refuse_protected(fs::current_path(), "--out"), InputError);
  EXPECT_THROW(io::refuse_protected(fs::current_path().parent_path(), "--out"), InputError);
  if (const char* home = std::getenv("HOME"); home && *home && fs::path(home) != "/") {
    EXPECT_THROW(io::refuse_protected(home, "--out"), InputError);
  }
  // A folder that is none of them, existing or not, passes.
  EXPECT_NO_THROW(io::refuse_protected(fs::current_path() / "runs" / "x", "--out"));
  EXPECT_NO_THROW(io::refuse_protected("runs/not_yet_there", "--out"));
}

TEST(Paths, SymlinksAreResolvedBeforeTheCheck) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep-paths-" + std::to_string(getpid()));
  fs::create_directories(dir / "inside");
  fs::create_symlink(fs::current_path(), dir / "to_cwd");
  fs::create_symlink("/", dir / "to_root");
  EXPECT_THROW(io::refuse_protected(dir / "to_cwd", "--out"), InputError);
  EXPECT_THROW(io::refuse_protected(dir / "to_root", "--out"), InputError);
  EXPECT_NO_THROW(io::refuse_protected(dir / "inside", "--out"));
  fs::remove(dir / "to_cwd");
  fs::remove(dir / "to_root");
  fs::remove(dir / "inside");
  fs::remove(dir);
}

TEST(Paths, TemporaryNamesAreUniqueAndRecognised) {
  const fs::path a = io::temporary_beside("runs/x/run.h5"),
                 b = io::temporary_beside("runs/x/run.h5");
  EXPECT_NE(a, b);
  long pid = 0;
  EXPECT_TRUE(io::is_temporary_name(a.filename().string(), &pid));
  EXPECT_EQ(pid, static_cast<long>(getpid()));
  for (const char* name : {"run.h5", "run.h5.tmp", "x.tmp-", "x.tmp-12", "x.tmp-12-", "x.tmp--3",
                           "x.tmp-1a-2", "x.tmp-1-2-3", "notes.tmp-old"})
    EXPECT_FALSE(io::is_temporary_name(name)) << name;
}

TEST(Paths, ASecondLockOnAFolderIsRefusedUntilTheFirstIsDropped) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep-lock-" + std::to_string(getpid()));
  fs::create_directories(dir);
  {
    io::FolderLock first(dir);
    try {
      io::FolderLock second(dir);
      ADD_FAILURE() << "a second lock was granted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("in use by process " + std::to_string(getpid())),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_NO_THROW(io::FolderLock again(dir));
  fs::remove(dir / io::FolderLock::kFileName);
  fs::remove(dir);
}

// A temporary is created exclusively: a file already at the next name (left
// by an earlier process with this pid) is skipped and never truncated.
TEST(Paths, TemporariesAreCreatedExclusivelyAndStaleSweepsTakeOnlyOurs) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("lockstep_tmp_" + std::to_string(::getpid()));
  fs::create_directories(dir / "checkpoints");
  const fs::path target = dir / "run.h5";
  const std::string probe = io::temporary_beside(target).string();  // counter k
  const std::string prefix = probe.substr(0, probe.rfind('-') + 1);
  const long k = std::stol(probe.substr(probe.rfind('-') + 1));
  const fs::path taken = prefix + std::to_string(k + 1);
  std::ofstream(taken) << "someone's";
  const fs::path made = io::create_temporary_beside(target);
  EXPECT_NE(made, taken);
  EXPECT_EQ(fs::file_size(made), 0u);
  std::ifstream in(taken);
  std::string text;
  in >> text;
  EXPECT_EQ(text, "someone's");
  // The sweep of a run folder: only temporaries of the files a session
  // writes, of a process that is gone (pid 4194304 is above Linux's pid_max).
  for (const char* name :
       {"run.h5.tmp-4194304-1", "notes.txt.tmp-4194304-1", "checkpoints/step_10.h5.tmp-4194304-2",
        "checkpoints/mine.h5.tmp-4194304-3"})
    std::ofstream(dir / name) << "x";
  runner::remove_stale_temporaries(dir);
  EXPECT_FALSE(fs::exists(dir / "run.h5.tmp-4194304-1"));
  EXPECT_FALSE(fs::exists(dir / "checkpoints/step_10.h5.tmp-4194304-2"));
  EXPECT_TRUE(fs::exists(dir / "notes.txt.tmp-4194304-1"));
  EXPECT_TRUE(fs::exists(dir / "checkpoints/mine.h5.tmp-4194304-3"));
  EXPECT_TRUE(fs::exists(taken));  // this process is alive: its names are left alone
  fs::remove_all(dir);
}

// The first line of a file ("" when it is missing).
std::string first_line(const fs::path& file) {
  std::string line;
  std::getline(std::ifstream(file), line);
  return line;
}

// Replaces the run folder `final_path` (--force) with one whose run.h5 says
// "new", `require_owned` standing in for the ownership check.
void replace_with_new_run(const fs::path& final_path,
                          const std::function<void(const fs::path&)>& require_owned) {
  runner::OutputFolder folder(final_path, true, false, require_owned);
  ASSERT_TRUE(folder.replacing());
  std::ofstream(folder.path() / "run.h5") << "new";
  folder.commit();
}

// A file that lands in the old folder after commit()'s check and before the
// swap (another program writing there) must not be deleted with the folder.
TEST(Paths, AFileAddedJustBeforeTheSwapKeepsTheOldFolder) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep_swap_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path final_path = dir / "run";
  fs::create_directories(final_path);
  std::ofstream(final_path / "run.h5") << "old";
  int checks = 0;
  const auto require_owned = [&](const fs::path& folder) {
    if (fs::exists(folder / "notes.txt"))
      throw InputError(folder.string() + ": holds notes.txt, which lockstep did not write");
    // The second check of the folder by its name is commit()'s (the first the
    // constructor's): the file arrives right after it passed.
    if (folder == final_path && ++checks == 2)
      std::ofstream(final_path / "notes.txt") << "written in the window";
  };
  fs::path new_run;
  {
    runner::OutputFolder folder(final_path, true, false, require_owned);
    ASSERT_TRUE(folder.replacing());
    new_run = folder.path();
    std::ofstream(new_run / "run.h5") << "new";
    EXPECT_THROW(folder.commit(), InputError);
  }
  EXPECT_EQ(first_line(final_path / "notes.txt"), "written in the window");
  EXPECT_EQ(first_line(final_path / "run.h5"), "old");
  EXPECT_EQ(first_line(new_run / "run.h5"), "new");  // the new run stays where the error says
  fs::remove_all(dir);
}

// A file that lands in the old folder after commit()'s last check (a program
// whose working directory is inside it) is kept, with its folder; only what
// was there when the folder was checked is deleted.
TEST(Paths, AFileAddedAfterTheLastCheckIsNotDeleted) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep_late_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path final_path = dir / "run";
  fs::create_directories(final_path / "checkpoints");
  std::ofstream(final_path / "run.h5") << "old";
  std::ofstream(final_path / "checkpoints" / "step_10.h5") << "old";
  fs::path old_path;
  const auto require_owned = [&](const fs::path& folder) {
    if (fs::exists(folder / "checkpoints" / "late.txt"))
      throw InputError(folder.string() + ": holds late.txt, which lockstep did not write");
    if (folder != final_path) {  // the check of the moved-aside folder: the file comes after it
      old_path = folder;
      std::ofstream(folder / "checkpoints" / "late.txt") << "written after the check";
    }
  };
  ASSERT_NO_FATAL_FAILURE(replace_with_new_run(final_path, require_owned));
  EXPECT_EQ(first_line(final_path / "run.h5"), "new");
  ASSERT_FALSE(old_path.empty());
  EXPECT_EQ(first_line(old_path / "checkpoints" / "late.txt"), "written after the check");
  EXPECT_FALSE(fs::exists(old_path / "run.h5"));                      // listed: deleted
  EXPECT_FALSE(fs::exists(old_path / "checkpoints" / "step_10.h5"));  // listed: deleted
  fs::remove_all(dir);
}

// A listed file replaced under its name after the last check (another
// program's file renamed over it) is no longer the file that was checked: it
// stays, with its folder; the rest of the list goes.
TEST(Paths, AFileReplacedAfterTheLastCheckIsNotDeleted) {
  const fs::path dir =
      fs::temp_directory_path() / ("lockstep_replaced_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path final_path = dir / "run";
  fs::create_directories(final_path / "checkpoints");
  std::ofstream(final_path / "run.h5") << "old";
  std::ofstream(final_path / "checkpoints" / "step_10.h5") << "old";
  std::ofstream(final_path / "checkpoints" / "step_20.h5") << "old";
  fs::path old_path;
  const auto require_owned = [&](const fs::path& folder) {
    if (folder == final_path) return;
    old_path = folder;  // the moved-aside folder, checked: now its file is replaced
    std::ofstream(dir / "theirs.h5") << "theirs";
    fs::rename(dir / "theirs.h5", folder / "checkpoints" / "step_10.h5");
  };
  ASSERT_NO_FATAL_FAILURE(replace_with_new_run(final_path, require_owned));
  EXPECT_EQ(first_line(final_path / "run.h5"), "new");
  ASSERT_FALSE(old_path.empty());
  EXPECT_EQ(first_line(old_path / "checkpoints" / "step_10.h5"), "theirs");
  EXPECT_FALSE(fs::exists(old_path / "run.h5"));                      // listed, unchanged: deleted
  EXPECT_FALSE(fs::exists(old_path / "checkpoints" / "step_20.h5"));  // listed, unchanged: deleted
  fs::remove_all(dir);
}

}  // namespace
}  // namespace lockstep
