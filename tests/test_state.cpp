// State buffers: stored with their shape, read back only into the same
// shape, and digested by part (or through an owner's running digest).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <vector>

#include "algos/train_log.h"
#include "engine/error.h"
#include "io/hdf5.h"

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
