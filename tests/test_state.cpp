// State buffers: stored with their shape, read back only into the same
// shape, and digested by part (or through an owner's running digest).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "algos/train_log.h"
#include "engine/error.h"
#include "io/hdf5.h"
#include "runner/run_files.h"

namespace lockstep {
namespace {
namespace fs = std::filesystem;

TEST(State, BuffersKeepTheirShapeAndAnotherShapeIsRefused) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep_state_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "state.h5").string();
  std::vector<double> table(2 * 3 * 4);
  for (size_t i = 0; i < table.size(); ++i) table[i] = static_cast<double>(i);
  std::vector<uint32_t> flat = {7, 8, 9};
  {
    io::H5Writer out(path, false, true);
    out.write("state", {view_of("q", table, StatePart::Parameters, {2, 3, 4}),
                        view_of("counters", flat, StatePart::Rng)});
    out.commit();
  }
  const io::H5Reader in(path);
  EXPECT_EQ(in.dims("state/q"), (std::vector<uint64_t>{2, 3, 4}));
  EXPECT_EQ(in.dims("state/counters"), (std::vector<uint64_t>{3}));
  std::vector<double> same(24, 0.0);
  in.read("state", {view_of("q", same, StatePart::Parameters, {2, 3, 4})});
  EXPECT_EQ(same, table);
  // As many elements in another layout (3 agents of 2 x 4): refused, naming both shapes.
  try {
    in.read("state", {view_of("q", same, StatePart::Parameters, {3, 2, 4})});
    ADD_FAILURE() << "read a [2 x 3 x 4] table as [3 x 2 x 4]";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("has shape [2 x 3 x 4], expected [3 x 2 x 4]"),
              std::string::npos)
        << e.what();
  }
  // A shape that does not hold the buffer is a bug, not input.
  std::vector<double> odd(5);
  io::H5Writer bad((dir / "bad.h5").string(), false);
  EXPECT_THROW(bad.write("state", view_of("x", odd, StatePart::Parameters, {2, 2})),
               std::logic_error);
  fs::remove_all(dir);
}

// A checkpoint whose state names other buffers than the trainer's (written
// by a lockstep that kept more or less state) is refused by the first name
// that differs, before any bits are compared, and no other checkpoint is
// suggested (they are all alike).
TEST(State, ACheckpointOfAnotherStateLayoutIsRefusedByName) {
  const fs::path run = fs::temp_directory_path() / ("lockstep_layout_" + std::to_string(getpid()));
  fs::remove_all(run);
  fs::create_directories(run / "checkpoints");
  const runner::RunInfo info{"ppo", "seed = 1\n", 1, 1};
  const runner::RunLog log;
  std::vector<float> alpha(4, 1.0f), beta(3, 2.0f), gamma(2, 3.0f);
  const fs::path checkpoint = runner::checkpoint_path(run, 0);
  runner::write_checkpoint(checkpoint, info,
                           {view_of("alpha", alpha, StatePart::Parameters),
                            view_of("beta", beta, StatePart::Environment)},
                           log, 0, 0);
  runner::write_run_file(run / "run.h5", info, log, checkpoint.filename().string());
  const auto refusal = [&](const std::vector<BufferView>& state,
                           runner::StateScope scope = runner::StateScope::Whole) -> std::string {
    try {
      runner::load_checkpoint(run, checkpoint, state, scope);
    } catch (const InputError& e) {
      return e.what();
    }
    return "loaded";
  };
  const std::string fewer = refusal({view_of("alpha", alpha, StatePart::Parameters)});
  EXPECT_NE(fewer.find("holds 'state/beta', which this build's trainer does not keep"),
            std::string::npos)
      << fewer;
  EXPECT_EQ(fewer.find("previous checkpoint"), std::string::npos) << fewer;
  // Evaluation and export read a part of a trainer's state (the policy's buffers).
  EXPECT_EQ(refusal({view_of("alpha", alpha, StatePart::Parameters)}, runner::StateScope::Part),
            "loaded");
  const std::string more = refusal({view_of("alpha", alpha, StatePart::Parameters),
                                    view_of("beta", beta, StatePart::Environment),
                                    view_of("gamma", gamma, StatePart::Environment)});
  EXPECT_NE(more.find("lacks 'state/gamma', which this build's trainer needs"), std::string::npos)
      << more;
  std::fill(beta.begin(), beta.end(), 0.0f);
  EXPECT_EQ(refusal({view_of("alpha", alpha, StatePart::Parameters),
                     view_of("beta", beta, StatePart::Environment)}),
            "loaded");
  EXPECT_EQ(beta, std::vector<float>(3, 2.0f));
  fs::remove_all(run);
}

// Files fuzz_hdf5 found that crash libhdf5 1.10.8 inside the library: one in
// HDF5's oldest format (a buffer overrun in H5Aexists_by_name), one in the
// 1.10 format whose checksums caught the damage (a wild free on the error
// path of H5Lget_name_by_idx). Neither carries a lockstep seal, so neither
// reaches libhdf5.
TEST(State, FilesThatCrashLibhdf5AreRefusedBeforeItParsesThem) {
  for (const char* name : {"hdf5_v0_corrupt.h5", "hdf5_v110_corrupt.h5"}) {
    const std::string path = std::string(LOCKSTEP_TEST_DATA) + "/bad/" + name;
    try {
      const io::H5Reader in(path);
      ADD_FAILURE() << "opened " << path;
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).find(path + ": not a file lockstep wrote"), 0u) << e.what();
    }
  }
}

// What lockstep writes is sealed: a file with any one bit flipped, cut short
// or grown is refused with one InputError naming it. Never a crash or a
// silently different value (the ASan preset runs this too). Unsealed, ~5% of
// these flips read back silently and some crash libhdf5.
TEST(State, EveryBitFlipOfAWrittenFileIsRefused) {
  const fs::path dir = fs::temp_directory_path() / ("lockstep_flip_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "state.h5").string();
  std::vector<float> params(37);
  for (size_t i = 0; i < params.size(); ++i) params[i] = 0.25f * static_cast<float>(i);
  std::vector<uint64_t> counters = {3, 1u << 20, 77};
  std::vector<double> returns(300);
  for (size_t i = 0; i < returns.size(); ++i) returns[i] = static_cast<double>(i) - 9.5;
  // More attributes than an object header holds compactly, and one long one:
  // the dense attribute storage (a fractal heap and a B-tree) is in the file too.
  const std::string config(3000, 'c');
  std::vector<std::string> names, values;
  for (char k = 'a'; k < 'a' + 12; ++k) {
    names.emplace_back(1, k);
    values.emplace_back(5, k);
  }
  {
    io::H5Writer out(path, false, true);
    out.write("state", {view_of("params", params, StatePart::Parameters, {37}),
                        view_of("counters", counters, StatePart::Rng)});
    out.write_array("episodes/return", Dtype::Float64, returns.data(), {returns.size()}, true);
    for (size_t k = 0; k < names.size(); ++k) out.attribute(names[k], values[k]);
    out.attribute("", "config", config);
    out.commit();
  }
  std::ifstream in_file(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in_file)), {});
  in_file.close();
  ASSERT_GT(bytes.size(), 1000u);
  {  // unchanged: reads back
    const io::H5Reader in(path);
    EXPECT_EQ(in.read_all<double>("episodes/return"), returns);
    EXPECT_EQ(in.attribute("config"), config);
  }
  const std::string changed_path = (dir / "changed.h5").string();
  auto refusal = [&](const std::string& content) -> std::string {
    std::ofstream(changed_path, std::ios::binary | std::ios::trunc) << content;
    try {
      const io::H5Reader in(changed_path);
      return "";
    } catch (const InputError& e) {
      return e.what();
    }
  };
  size_t refused = 0;
  for (size_t at = 0; at < bytes.size(); ++at) {
    std::string copy = bytes;
    copy[at] = static_cast<char>(copy[at] ^ (1 << (at % 8)));
    const std::string message = refusal(copy);
    refused += message.find(changed_path + ": ") == 0;
    if (message.empty()) ADD_FAILURE() << "a flip at byte " << at << " was not refused";
  }
  EXPECT_EQ(refused, bytes.size());
  EXPECT_NE(refusal(bytes.substr(0, bytes.size() - 1)).find(": truncated or extended"),
            std::string::npos);
  EXPECT_NE(refusal(bytes + '\0').find(": truncated or extended"), std::string::npos);
  EXPECT_NE(refusal(bytes.substr(0, 100)).find(": not a file lockstep wrote"), std::string::npos);
  EXPECT_NE(refusal(bytes.substr(0, 600) + std::string(bytes.size() - 600, 'x')).find(": corrupt"),
            std::string::npos);
  fs::remove_all(dir);
}

TEST(State, ARunningDigestStandsForItsBuffersBytes) {
  std::vector<float> params = {1, 2, 3};
  std::vector<uint8_t> rows(1 << 20, 0);
  std::vector<uint64_t> rows_digest = {1, 2};
  BufferView replay = view_of("replay_rows", rows, StatePart::Replay);
  replay.running_digest = rows_digest.data();
  const std::vector<BufferView> state = {view_of("params", params, StatePart::Parameters), replay};
  const algos::StateDigest before = algos::digest_of(state);
  // Bytes the running digest does not know of do not count: it is the owner's
  // record of what it wrote, and the state digest reads nothing else of it.
  rows[12345] = 1;
  EXPECT_EQ(algos::digest_of(state), before);
  // A new running digest changes the total (replay has no part digest of its own yet).
  rows_digest[1] = 3;
  const algos::StateDigest after = algos::digest_of(state);
  EXPECT_NE(after.total, before.total);
  EXPECT_EQ(after.parameters, before.parameters);
  // And a parameter changes its part and the total.
  params[1] = 5;
  EXPECT_NE(algos::digest_of(state).parameters, before.parameters);
}

}  // namespace
}  // namespace lockstep
