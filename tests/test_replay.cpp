// Replay storage and the sum tree, on cases small enough to compute by hand.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <set>
#include <vector>

#include "engine/replay.h"
#include "engine/sum_tree.h"

namespace lockstep {
namespace {

TEST(SumTree, SumsAndFindsByPrefixMass) {
  SumTree tree(5);  // 8 leaves
  EXPECT_EQ(tree.leaves(), 8u);
  const double priorities[5] = {1.0, 0.0, 2.0, 0.5, 0.5};
  for (size_t k = 0; k < 5; ++k) tree.set(k, priorities[k]);
  EXPECT_EQ(tree.total(), 4.0);
  // Prefix intervals: [0, 1) -> 0, (leaf 1 is empty), [1, 3) -> 2, [3, 3.5) -> 3, [3.5, 4) -> 4.
  EXPECT_EQ(tree.find(0.0), 0u);
  EXPECT_EQ(tree.find(0.999), 0u);
  EXPECT_EQ(tree.find(1.0), 2u);
  EXPECT_EQ(tree.find(2.999), 2u);
  EXPECT_EQ(tree.find(3.0), 3u);
  EXPECT_EQ(tree.find(3.7), 4u);
  EXPECT_EQ(tree.find(4.0), 4u);  // the edge never lands on an empty leaf
  tree.set(2, 0.0);
  EXPECT_EQ(tree.total(), 2.0);
  EXPECT_EQ(tree.find(1.2), 3u);  // [1, 1.5) is leaf 3 now, [1.5, 2) leaf 4
  EXPECT_EQ(tree.find(1.5), 4u);
  // Inner nodes are left + right of the current leaves: a tree set in another
  // order holds the same bits.
  SumTree other(5);
  for (size_t k : {4, 3, 2, 1, 0}) other.set(k, k == 2 ? 0.0 : priorities[k]);
  EXPECT_EQ(other.total(), tree.total());
  for (double mass : {0.1, 1.2, 1.9}) EXPECT_EQ(other.find(mass), tree.find(mass));
}

ReplaySpec small_spec(size_t n_step, bool prioritized = false) {
  ReplaySpec s;
  s.instances = 2;
  s.capacity = 2 * 6;  // 6 slots
  s.obs_dim = 1;
  s.max_episode_steps = 2;  // instance 1's truncation
  s.n_step = n_step;
  s.gamma = 0.5;
  s.prioritized = prioritized;
  s.alpha = 1.0;
  return s;
}

// Step t of instance i: observation 10 t + i, reward t + 1; instance 0's
// episode terminates at step 2, instance 1's is truncated at step 1 (final
// observation -2). The observation before step t + 1 is 10 (t + 1) + i,
// whether or not an episode ended (the new episode's first).
void fill(ReplayBuffer& replay, int steps) {
  for (int t = 0; t < steps; ++t) {
    const std::vector<float> obs = {10.0f * t, 10.0f * t + 1},
                             next = {10.0f * (t + 1), 10.0f * (t + 1) + 1};
    std::vector<float> final_next = next;
    if (t == 2) final_next[0] = -1;  // instance 0's final observation
    if (t == 1) final_next[1] = -2;  // instance 1's
    const std::vector<int32_t> actions = {t % 2, 1};
    const std::vector<double> rewards = {t + 1.0, t + 1.0};
    const std::vector<uint8_t> terminated = {t == 2, 0}, truncated = {0, t == 1};
    replay.add(obs, actions, rewards, terminated, truncated, final_next);
  }
}

// Every sampleable row, by its observation (the batch is large enough to hit each).
std::map<float, std::vector<float>> rows_by_obs(const ReplayBuffer& replay) {
  ReplayBatch batch(replay.spec(), 400);
  replay.sample(1, 0, 400, 0.0, batch);
  std::map<float, std::vector<float>> rows;
  for (size_t b = 0; b < batch.size; ++b)
    rows[batch.obs[b]] = {batch.returns[b], batch.discounts[b], batch.next_obs[b]};
  return rows;
}

TEST(Replay, NStepReturnsStopAtTheEndOfAnEpisode) {
  ReplayBuffer replay(small_spec(3));
  fill(replay, 6);
  EXPECT_EQ(replay.rows(), 12u);
  // Steps 0-2: steps 3-5 wait for their 3 steps and the observation after them.
  EXPECT_EQ(replay.sampleable_rows(), 6u);
  const auto rows = rows_by_obs(replay);
  ASSERT_EQ(rows.size(), 6u);
  // Instance 0, step 0: 1 + 0.5 x 2 + 0.25 x 3, and step 2 terminated: no
  // bootstrap (the next observation is the new episode's first, 30, weighed 0).
  EXPECT_EQ(rows.at(0.0f), (std::vector<float>{2.75f, 0.0f, 30.0f}));
  EXPECT_EQ(rows.at(10.0f), (std::vector<float>{2.0f + 1.5f, 0.0f, 30.0f}));
  EXPECT_EQ(rows.at(20.0f), (std::vector<float>{3.0f, 0.0f, 30.0f}));
  // Instance 1, step 0: truncated at step 1, bootstrapped from its final
  // observation with gamma^2.
  EXPECT_EQ(rows.at(1.0f), (std::vector<float>{1.0f + 0.5f * 2, 0.25f, -2.0f}));
  EXPECT_EQ(rows.at(11.0f), (std::vector<float>{2.0f, 0.5f, -2.0f}));
  // Step 2 of instance 1 (a new episode): three full steps, bootstrapped from
  // the observation before step 5.
  EXPECT_EQ(rows.at(21.0f), (std::vector<float>{3.0f + 0.5f * 4 + 0.25f * 5, 0.125f, 51.0f}));
}

TEST(Replay, TheRingOverwritesTheOldestSlotAndSamplesAreAFunctionOfSeedAndUpdate) {
  ReplayBuffer replay(small_spec(1));
  fill(replay, 8);  // 6 slots: steps 0 and 1 are overwritten
  EXPECT_EQ(replay.rows(), 12u);
  const auto rows = rows_by_obs(replay);
  EXPECT_EQ(rows.size(), 10u);  // steps 2-6: step 7 waits for the observation after it
  EXPECT_EQ(rows.count(0.0f) + rows.count(11.0f) + rows.count(70.0f), 0u);
  EXPECT_EQ(rows.at(60.0f), (std::vector<float>{7.0f, 0.5f, 70.0f}));
  ReplayBatch a(replay.spec(), 16), b(replay.spec(), 16), c(replay.spec(), 16);
  replay.sample(5, 9, 16, 0.0, a);
  replay.sample(5, 9, 16, 0.0, b);
  replay.sample(5, 10, 16, 0.0, c);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_NE(a.rows, c.rows);
}

TEST(Replay, PrioritiesSetTheSamplingOddsAndTheImportanceWeights) {
  ReplayBuffer replay(small_spec(1, true));
  fill(replay, 3);  // 4 sampleable rows, all at the initial largest priority 1
  ReplayBatch batch(replay.spec(), 4);
  replay.sample(3, 0, 4, 1.0, batch);
  for (float w : batch.weights) EXPECT_EQ(w, 1.0f);
  // Rows 0-3 (slot x 2 + instance) get priorities 1, 1, 3, 3 (|TD error| + eps, alpha = 1):
  // each of 4 stratified draws lands in one slice of the total 8.
  const std::vector<uint64_t> rows = {0, 1, 2, 3};
  const std::vector<float> errors = {1.0f, 1.0f, 3.0f, 3.0f};
  replay.update_priorities(rows, errors);
  replay.sample(3, 1, 4, 1.0, batch);
  // Slices [0, 2) -> rows 0, 1; [2, 4), [4, 6), [6, 8) -> row 2 or 3.
  EXPECT_LT(batch.rows[0], 2u);
  for (size_t b = 1; b < 4; ++b) EXPECT_GE(batch.rows[b], 2u);
  // Weights (N P)^-1 over the largest: rows of priority 1 weigh 1, of priority 3 weigh 1/3.
  EXPECT_FLOAT_EQ(batch.weights[0], 1.0f);
  for (size_t b = 1; b < 4; ++b) EXPECT_NEAR(batch.weights[b], 1.0f / 3.0f, 1e-6);
  // A new row enters at the largest priority so far (3 + eps).
  ReplayBuffer grown(small_spec(1, true));
  fill(grown, 3);
  grown.update_priorities(rows, errors);
  fill(grown, 1);  // slot 3 is stored, so slot 2's rows 4 and 5 are complete
  grown.sample(3, 2, 4, 0.0, batch);
  size_t new_rows = 0;
  for (size_t b = 0; b < 4; ++b) new_rows += batch.rows[b] >= 4;
  EXPECT_GE(new_rows, 1u);  // 6 of the total 14 (+ eps) is theirs
}

// uint8 observations keep their dtype: bits for 0/1 grids, bytes otherwise;
// a batch decodes them to the same float values, and bits take an eighth.
TEST(Replay, ByteAndBitObservationsDecodeToTheirValues) {
  for (auto storage : {ReplaySpec::Storage::Bytes, ReplaySpec::Storage::Bits}) {
    ReplaySpec s;
    s.instances = 1;
    s.capacity = 4;
    s.obs_dim = 13;  // not a whole number of bytes of bits
    s.storage = storage;
    s.max_episode_steps = 3;
    ReplayBuffer replay(s);
    const bool bits = storage == ReplaySpec::Storage::Bits;
    EXPECT_EQ(s.obs_bytes(), bits ? 2u : 13u);
    std::vector<std::vector<uint8_t>> frames;
    for (int t = 0; t < 4; ++t) {
      std::vector<uint8_t> frame(13);
      for (size_t k = 0; k < 13; ++k)
        frame[k] = static_cast<uint8_t>(bits ? (k * 7 + t) % 3 == 0 : (k * 37 + t * 11) % 256);
      frames.push_back(frame);
    }
    std::vector<uint8_t> final_frame(13, bits ? 1 : 200);
    const std::vector<int32_t> action = {0};
    const std::vector<double> reward = {1.0};
    for (int t = 0; t < 4; ++t) {
      const std::vector<uint8_t> terminated = {0}, truncated = {t == 1};
      replay.add(ObsRows{{}, frames[t]}, action, reward, terminated, truncated,
                 ObsRows{{}, final_frame});
    }
    ReplayBatch batch(s, 64);
    replay.sample(2, 0, 64, 0.0, batch);
    size_t seen_final = 0;
    for (size_t b = 0; b < 64; ++b) {
      const size_t t = batch.rows[b];  // one instance: the row is the step
      ASSERT_LT(t, 3u);
      for (size_t k = 0; k < 13; ++k) {
        EXPECT_EQ(batch.obs[b * 13 + k], static_cast<float>(frames[t][k]));
        const float next = t == 1 ? final_frame[k] : frames[t + 1][k];
        EXPECT_EQ(batch.next_obs[b * 13 + k], next);
      }
      seen_final += t == 1;
    }
    EXPECT_GT(seen_final, 0u);
  }
}

// A lane's final observations live in a ring of slots / limit + 2 entries:
// however often it truncates, every truncated row still in the buffer finds its own.
TEST(Replay, EveryTruncatedRowKeepsItsFinalObservation) {
  ReplaySpec s;
  s.instances = 1;
  s.capacity = 20;
  s.obs_dim = 1;
  s.max_episode_steps = 3;  // a truncation every third step at most
  ReplayBuffer replay(s);
  EXPECT_EQ(s.final_slots(), 20u / 3 + 2);
  for (int t = 0; t < 100; ++t) {
    const std::vector<float> obs = {static_cast<float>(t)}, final_obs = {-static_cast<float>(t)};
    const std::vector<int32_t> action = {0};
    const std::vector<double> reward = {0.0};
    const std::vector<uint8_t> terminated = {0}, truncated = {t % 3 == 2};
    replay.add(obs, action, reward, terminated, truncated, final_obs);
  }
  ReplayBatch batch(s, 500);
  replay.sample(4, 0, 500, 0.0, batch);
  for (size_t b = 0; b < 500; ++b) {
    const float t = batch.obs[b];
    const bool truncated = static_cast<int>(t) % 3 == 2;
    EXPECT_EQ(batch.next_obs[b], truncated ? -t : t + 1) << t;
  }
}

// Byte frames stacked `stack` deep on `lanes` lanes of `slots` slots, episodes of at most 4 steps.
ReplaySpec byte_stacks(size_t lanes, size_t slots, size_t pixels, size_t stack) {
  ReplaySpec s;
  s.instances = lanes;
  s.capacity = lanes * slots;
  s.obs_dim = pixels * stack;
  s.frame_stack = stack;
  s.storage = ReplaySpec::Storage::Bytes;
  s.max_episode_steps = 4;
  return s;
}

// Frame stacks stored once per frame: every sampled stack (and next stack,
// the final one after a truncation) is the one the pipeline showed, episode
// starts padded with their first frame; frames cost a third of the stack.
TEST(Replay, FrameStacksAreRebuiltFromOneFrameARow) {
  constexpr size_t kStack = 3, kPixels = 2, kLanes = 2, kSlots = 12;
  for (bool prioritized : {false, true}) {
    ReplaySpec s = byte_stacks(kLanes, kSlots, kPixels, kStack);
    s.prioritized = prioritized;
    ReplayBuffer replay(s);
    EXPECT_EQ(s.obs_bytes(), kPixels);
    // The pipeline: stacks [pixel][frame], oldest frame first.
    auto frame_of = [](int t, size_t i, int base) {
      return std::vector<uint8_t>{static_cast<uint8_t>(base + t), static_cast<uint8_t>(i)};
    };
    auto fill = [&](const std::vector<uint8_t>& f) {
      std::vector<uint8_t> stack(kPixels * kStack);
      for (size_t p = 0; p < kPixels; ++p)
        for (size_t j = 0; j < kStack; ++j) stack[p * kStack + j] = f[p];
      return stack;
    };
    auto push = [&](std::vector<uint8_t> stack, const std::vector<uint8_t>& f) {
      for (size_t p = 0; p < kPixels; ++p) {
        for (size_t j = 0; j + 1 < kStack; ++j) stack[p * kStack + j] = stack[p * kStack + j + 1];
        stack[p * kStack + kStack - 1] = f[p];
      }
      return stack;
    };
    std::vector<std::vector<uint8_t>> current(kLanes);
    for (size_t i = 0; i < kLanes; ++i) current[i] = fill(frame_of(0, i, 0));
    std::vector<int> length(kLanes, 0);
    // What each slot held: (obs stack, next stack, terminated) per lane.
    std::map<size_t, std::vector<std::vector<uint8_t>>> obs_at, next_at;
    std::map<size_t, std::vector<uint8_t>> terminated_at;
    for (int t = 0; t < 40; ++t) {
      std::vector<uint8_t> obs, final_obs(kLanes * kPixels * kStack), terminated(kLanes),
          truncated(kLanes);
      std::vector<std::vector<uint8_t>> next(kLanes);
      for (size_t i = 0; i < kLanes; ++i) {
        obs.insert(obs.end(), current[i].begin(), current[i].end());
        ++length[i];
        terminated[i] = i == 0 && t % 5 == 3;
        truncated[i] = !terminated[i] && length[i] == 4;
        if (terminated[i] || truncated[i]) {
          next[i] = push(current[i], frame_of(t, i, 200));  // the final frame
          std::copy(next[i].begin(), next[i].end(), final_obs.begin() + i * kPixels * kStack);
          current[i] = fill(frame_of(t + 1, i, 0));
          length[i] = 0;
        } else {
          next[i] = current[i] = push(current[i], frame_of(t + 1, i, 0));
        }
      }
      const size_t slot = static_cast<size_t>(t) % kSlots;
      obs_at[slot] = {std::vector<uint8_t>(obs.begin(), obs.begin() + 6),
                      std::vector<uint8_t>(obs.begin() + 6, obs.end())};
      next_at[slot] = next;
      terminated_at[slot] = terminated;
      const std::vector<int32_t> actions(kLanes, 0);
      const std::vector<double> rewards(kLanes, 1.0);
      replay.add(ObsRows{{}, obs}, actions, rewards, terminated, truncated, ObsRows{{}, final_obs});
    }
    // 12 slots: the newest waits for its next frame, the oldest two lack older frames.
    EXPECT_EQ(replay.sampleable_rows(), (kSlots - 1 - (kStack - 1)) * kLanes);
    ReplayBatch batch(s, 300);
    replay.sample(9, 0, 300, 0.0, batch);
    std::set<uint64_t> seen;
    for (size_t b = 0; b < 300; ++b) {
      const size_t slot = batch.rows[b] / kLanes, i = batch.rows[b] % kLanes;
      seen.insert(batch.rows[b]);
      for (size_t k = 0; k < kPixels * kStack; ++k) {
        ASSERT_EQ(batch.obs[b * 6 + k], obs_at[slot][i][k]) << "slot " << slot << " lane " << i;
        if (terminated_at[slot][i]) continue;  // weighed 0: any observation will do
        ASSERT_EQ(batch.next_obs[b * 6 + k], next_at[slot][i][k])
            << "slot " << slot << " lane " << i;
      }
    }
    EXPECT_EQ(seen.size(), replay.sampleable_rows()) << prioritized;
  }
}

// Reading the stored episodes back (export --source replay): every episode
// whose first and last rows are still stored, with its observations as the
// pipeline showed them (stacks made whole) and the observation after its last
// step, a termination's too when keep_end_obs is on; the oldest slot after the
// ring wraps is never taken for a start (its predecessor is gone).
TEST(Replay, StoredEpisodesReadBackWholeWithTheirEndObservations) {
  constexpr size_t kStack = 2, kPixels = 2, kLanes = 2, kSlots = 10;
  for (bool keep : {true, false}) {
    ReplaySpec s = byte_stacks(kLanes, kSlots, kPixels, kStack);
    s.keep_end_obs = keep;
    ReplayBuffer replay(s);
    // Frame of step t on lane i: {t, 100 + i} (end frames {200 + t, i}); stacks [pixel][frame].
    auto stack_of = [](const std::vector<std::array<uint8_t, 2>>& frames) {
      std::vector<uint8_t> stack(kPixels * kStack);
      for (size_t p = 0; p < kPixels; ++p)
        for (size_t j = 0; j < kStack; ++j) stack[p * kStack + j] = frames[j][p];
      return stack;
    };
    struct Episode {
      size_t first_written = 0;  // the slot (in written order) of its first row
      std::vector<std::vector<uint8_t>> obs;
      std::vector<uint8_t> end;
      bool terminated = false;
    };
    std::vector<std::vector<Episode>> episodes(kLanes);
    std::vector<std::vector<std::array<uint8_t, 2>>> frames(kLanes);
    for (size_t i = 0; i < kLanes; ++i) {
      frames[i] = {{0, uint8_t(100 + i)}, {0, uint8_t(100 + i)}};
      episodes[i].push_back({0, {}, {}, false});
    }
    constexpr int kSteps = 32;  // the newest row ends lane 0's episode (t = 31)
    for (int t = 0; t < kSteps; ++t) {
      std::vector<uint8_t> obs, final_obs(kLanes * kPixels * kStack), terminated(kLanes),
          truncated(kLanes);
      for (size_t i = 0; i < kLanes; ++i) {
        Episode& e = episodes[i].back();
        e.obs.push_back(stack_of(frames[i]));
        obs.insert(obs.end(), e.obs.back().begin(), e.obs.back().end());
        terminated[i] = i == 0 && t % 3 == 1;
        truncated[i] = !terminated[i] && e.obs.size() == 4;
        if (terminated[i] || truncated[i]) {
          e.end = stack_of({frames[i][1], {uint8_t(200 + t), uint8_t(i)}});
          e.terminated = terminated[i];
          std::copy(e.end.begin(), e.end.end(), final_obs.begin() + i * kPixels * kStack);
          const uint8_t first = static_cast<uint8_t>(t + 1);
          frames[i] = {{first, uint8_t(100 + i)}, {first, uint8_t(100 + i)}};
          episodes[i].push_back({static_cast<size_t>(t + 1), {}, {}, false});
        } else {
          frames[i] = {frames[i][1], {uint8_t(t + 1), uint8_t(100 + i)}};
        }
      }
      const std::vector<int32_t> actions = {t, -t};
      const std::vector<double> rewards = {0.5 * t, -0.5 * t};
      replay.add(ObsRows{{}, obs}, actions, rewards, terminated, truncated, ObsRows{{}, final_obs});
    }
    // Expected: the episodes that began at or after the oldest stored slot
    // plus one and have ended (their end observation kept, or truncated).
    const size_t oldest_written = kSteps - kSlots;
    std::vector<float> got(kPixels * kStack);
    size_t found = 0;
    for (size_t i = 0; i < kLanes; ++i) {
      for (const Episode& e : episodes[i]) {
        const bool stored = e.first_written > oldest_written && !e.end.empty();
        const size_t slot = e.first_written % kSlots;
        if (e.first_written < oldest_written || e.obs.empty()) continue;  // gone, or not begun
        EXPECT_EQ(replay.begins_episode(slot, i), e.first_written > oldest_written)
            << "lane " << i << " episode at " << e.first_written;
        if (!stored) continue;
        ++found;
        for (size_t k = 0; k < e.obs.size(); ++k) {
          const size_t at = (e.first_written + k) % kSlots;
          replay.observation(at, i, got.data());
          for (size_t v = 0; v < got.size(); ++v) ASSERT_EQ(got[v], e.obs[k][v]) << k;
          EXPECT_EQ(replay.action(at, i),
                    i == 0 ? int(e.first_written + k) : -int(e.first_written + k));
          EXPECT_EQ(replay.reward(at, i), (i == 0 ? 0.5f : -0.5f) * float(e.first_written + k));
          const bool last = k + 1 == e.obs.size();
          EXPECT_EQ(replay.terminated(at, i) || replay.truncated(at, i), last);
        }
        const size_t last_slot = (e.first_written + e.obs.size() - 1) % kSlots;
        const bool has_end = replay.end_observation(last_slot, i, got.data());
        EXPECT_EQ(has_end, keep || !e.terminated);
        if (has_end) {
          for (size_t v = 0; v < got.size(); ++v) ASSERT_EQ(got[v], e.end[v]) << "end";
        }
      }
    }
    EXPECT_GE(found, 4u);
    // The oldest slot after the wrap is no start, whatever its predecessor was.
    for (size_t i = 0; i < kLanes; ++i)
      EXPECT_FALSE(replay.begins_episode(replay.slot_at_age(0), i));
  }
}

TEST(Replay, TheRunningDigestFollowsWhatWasWritten) {
  ReplayBuffer a(small_spec(1, true)), b(small_spec(1, true));
  fill(a, 3);
  fill(b, 3);
  auto digest = [](ReplayBuffer& r) {
    for (const BufferView& v : r.state_buffers())
      if (v.name == "replay_digest")
        return std::vector<uint64_t>(static_cast<const uint64_t*>(v.data),
                                     static_cast<const uint64_t*>(v.data) + 2);
    return std::vector<uint64_t>{};
  };
  EXPECT_EQ(digest(a), digest(b));
  const std::vector<uint64_t> rows = {1};
  const std::vector<float> errors = {2.0f};
  a.update_priorities(rows, errors);
  EXPECT_NE(digest(a), digest(b));
  b.update_priorities(rows, errors);
  EXPECT_EQ(digest(a), digest(b));
}

}  // namespace
}  // namespace lockstep
