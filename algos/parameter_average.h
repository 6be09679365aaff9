#pragma once
// A moving average of a policy's parameters: with `eval_average_tau` > 0 it
// is the policy that evaluation, render and export act with, while training
// goes on with the live parameters (weight averaging: Nikishin et al. 2018;
// PPO-EWMA, Hilton et al. 2022). A2C's greedy return on LunarLander swings
// by ~80 between checkpoints 100k steps apart; the average's ends above 200
// on 29 of 30 seeds (bench/RESULTS.md). The on-policy learners average the
// whole actor-critic, DDPG, TD3 and SAC their actor.
#include <cstdint>
#include <string>
#include <vector>

#include "engine/state.h"

namespace lockstep::algos {

class ParameterAverage {
 public:
  // Averages the float parameter buffers `live` (which must outlive this);
  // tau == 0: off, and no state.
  ParameterAverage(std::vector<BufferView> live, double tau);
  bool enabled() const { return tau_ > 0.0; }
  // After an update: average += w (params - average) with w = max(tau, 1/n),
  // n the updates averaged with this one: the plain mean of the first 1/tau
  // updates' parameters, then an exponential average with weight tau.
  void update();
  // "average_<buffer>" for each of the live buffers, and the count.
  void append_state(std::vector<BufferView>& views);
  // The name the average of parameter buffer `name` is checkpointed under.
  static std::string name_of(const std::string& name) { return "average_" + name; }

 private:
  double tau_;
  std::vector<BufferView> live_;
  std::vector<std::vector<float>> average_;
  std::vector<uint64_t> updates_{0};
};

}  // namespace lockstep::algos
