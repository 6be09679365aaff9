#pragma once
// The optimiser config every learner declares in its own table (ppo.lr,
// dqn.lr, ...) and the optimiser over a learner's parameter blocks.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "engine/config_fields.h"
#include "engine/state.h"
#include "kernels/optim.h"

namespace lockstep::algos {

// One optimiser over several parameter blocks (elementwise, so one instance
// per block is exactly the joint optimiser), with global-norm clipping across
// all blocks as torch.nn.utils.clip_grad_norm_ over model.parameters().
struct OptimizerConfig {
  // adam; rmsprop (torch's); rmsprop_centered (torch's centered=True:
  // MinAtar's DQN); rmsprop_tf1 (tf.train.RMSPropOptimizer, eps inside the
  // square root, with momentum: the book's DQN).
  std::string kind = "adam";
  double lr = 2.5e-4;
  double final_lr = 0.0;  // with anneal_lr
  bool anneal_lr = true;  // linear from lr to final_lr over the run (CleanRL)
  double adam_eps = 1e-5;
  double beta1 = 0.9, beta2 = 0.999;
  double rmsprop_alpha = 0.99, rmsprop_eps = 1e-5;
  double rmsprop_momentum = 0.0;
  double weight_decay = 0.0;   // L2 on the gradient (the book's 5e-4)
  double max_grad_norm = 0.5;  // <= 0: no clipping
};
template <class V>
void visit_fields(V& v, OptimizerConfig& c, const std::string& t) {
  using namespace config;
  v(t + ".optimizer", c.kind,
    "adam, rmsprop (torch's), rmsprop_centered (torch's centered: MinAtar's DQN) or rmsprop_tf1 "
    "(TF-1's, the book's DQN)",
    OneOf{"adam", "rmsprop", "rmsprop_centered", "rmsprop_tf1"});
  v(t + ".lr", c.lr, "step size", positive);
  v(t + ".final_lr", c.final_lr, "the step size at the end, with anneal_lr", non_negative);
  v(t + ".anneal_lr", c.anneal_lr, "linear from lr to final_lr over the run (CleanRL)");
  v(t + ".adam_eps", c.adam_eps, "Adam's epsilon", positive);
  v(t + ".beta1", c.beta1, "Adam's first-moment decay", fraction);
  v(t + ".beta2", c.beta2, "Adam's second-moment decay", fraction);
  v(t + ".rmsprop_alpha", c.rmsprop_alpha, "RMSprop's decay", fraction);
  v(t + ".rmsprop_eps", c.rmsprop_eps, "RMSprop's epsilon", positive);
  v(t + ".rmsprop_momentum", c.rmsprop_momentum, "RMSprop's momentum", fraction);
  v(t + ".weight_decay", c.weight_decay, "L2 added to the gradient (the book's 5e-4)",
    non_negative);
  v(t + ".max_grad_norm", c.max_grad_norm, "global-norm clipping; <= 0: none");
}

class BlockOptimizer {
 public:
  BlockOptimizer(const OptimizerConfig& config, const std::vector<std::span<float>>& blocks,
                 uint64_t total_updates);
  // Clips (if configured) and steps; returns the gradient norm before clipping.
  double step(const std::vector<std::span<float>>& params,
              const std::vector<std::span<float>>& grads, uint64_t update);
  double lr_at(uint64_t update) const { return schedule_.at(update); }
  std::vector<BufferView> state_buffers();

 private:
  OptimizerConfig config_;
  kernels::LrSchedule schedule_;
  std::vector<kernels::Adam> adam_;
  std::vector<kernels::RmsProp> rmsprop_;
};

}  // namespace lockstep::algos
