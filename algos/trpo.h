#pragma once
// Trust Region Policy Optimization (Schulman et al. 2015) with SB3-contrib's
// TRPO semantics as the defaults: a natural-gradient step on the surrogate
// E[ratio A] inside a KL trust region, found by conjugate gradient on exact
// Fisher-vector products and a backtracking line search; the value function
// fitted by Adam on minibatches.
#include <cstdint>
#include <vector>

#include "algos/on_policy.h"
#include "kernels/conjugate_gradient.h"

namespace lockstep::algos {

// [trpo], besides the shared keys of OnPolicyConfig (lr, gamma, ... in the
// same table); SB3-contrib's defaults.
struct TrpoConfig : OnPolicyConfig {
  double target_kl = 0.01;          // delta: the bound on the mean KL(old || new)
  size_t cg_iterations = 15;        // conjugate-gradient iterations per update
  double cg_damping = 0.1;          // solves (F + damping I) x = g
  double cg_residual_tol = 1e-10;   // CG stops once |r|^2 is below this
  size_t line_search_steps = 10;    // step sizes tried before the update is dropped
  double line_search_shrink = 0.8;  // each try's step is this times the last one's
  size_t critic_epochs = 10;        // passes of the value fit over the rollout
  size_t critic_minibatch = 128;    // rows per value-fit step
  TrpoConfig() {
    rollout_steps = 2048;
    ent_coef = 0.0;  // > 0: an entropy bonus in the surrogate
    vf_coef = 2.0;   // x 0.5 (V - R)^2: SB3's mean squared error
    optim.lr = 1e-3;
    optim.anneal_lr = false;
    optim.max_grad_norm = 0.0;  // SB3 does not clip the value fit
  }
};
template <class V>
void visit_fields(V& v, TrpoConfig& c) {
  using namespace config;
  visit_fields(v, static_cast<OnPolicyConfig&>(c), "trpo");
  v("trpo.target_kl", c.target_kl, "delta: the bound on the mean KL(old || new) of a step",
    positive);
  v("trpo.cg_iterations", c.cg_iterations, "conjugate-gradient iterations per update",
    between(1, 1000));
  v("trpo.cg_damping", c.cg_damping, "solves (F + damping I) x = g", non_negative);
  v("trpo.cg_residual_tol", c.cg_residual_tol, "CG stops once |r|^2 falls below this",
    non_negative);
  v("trpo.line_search_steps", c.line_search_steps, "step sizes tried before the update is dropped",
    between(1, 1000));
  v("trpo.line_search_shrink", c.line_search_shrink, "each try's step is this times the last's",
    Range{0, 1, true, true});
  v("trpo.critic_epochs", c.critic_epochs, "passes of the value fit over the rollout",
    between(1, 100000));
  v("trpo.critic_minibatch", c.critic_minibatch, "rows per value-fit step (Adam)", at_least(1));
}
// Every declared check, then what they cannot say (a shared trunk, the value
// minibatch against the rollout, the memory budget), naming the key.
void validate(const TrpoConfig& config);

// The surrogate and the trust region's measure at some policy.
struct Surrogate {
  double objective = 0;  // E[ratio A] + ent_coef E[H]
  double kl = 0;         // mean KL(old || this policy)
  double entropy = 0;    // mean entropy
};

// Backtracking: tries the step sizes max_step x shrink^k, k = 0, 1, ... <
// line_search_steps, and returns the first k whose policy (try_step(size) ->
// Surrogate) keeps the mean KL below target_kl and improves on `before`;
// line_search_steps if none does (no step is then taken).
template <class TryStep>
size_t backtracking_line_search(TryStep&& try_step, const Surrogate& before, double max_step,
                                const TrpoConfig& c, Surrogate& accepted) {
  double size = max_step;
  for (size_t k = 0; k < c.line_search_steps; ++k, size *= c.line_search_shrink) {
    const Surrogate after = try_step(size);
    if (after.kl < c.target_kl && after.objective > before.objective) {
      accepted = after;
      return k;
    }
  }
  return c.line_search_steps;
}

class Trpo {
 public:
  Trpo(const TrpoConfig& config, ThreadPool& pool);
  // One update (a rollout, the policy's step, the value fit), counted; its stats.
  UpdateStats iterate();
  OnPolicyRun& run() { return run_; }

 private:
  void policy_step(UpdateStats& stats);
  // E[ratio A] + ent_coef E[H] and the mean KL(old || current) on the last
  // forward, summed per shard, then over shards in order.
  Surrogate evaluate();
  void fit_value(UpdateStats& stats);
  // out = (F + damping I) v.
  void damped_fisher(std::span<const float> v, std::span<float> out);

  TrpoConfig config_;
  OnPolicyRun run_;
  size_t batch_;
  // Preallocated: the old policy's distributions, flat policy vectors, value-fit gathers.
  std::vector<float> old_distributions_;  // batch x distribution_width()
  std::vector<float> gradient_, direction_, product_, old_params_, trial_;
  kernels::CgBuffers cg_;
  std::vector<uint32_t> order_;
  std::vector<float> mb_obs_;
  std::vector<Surrogate> shard_sums_;
  std::vector<double> shard_loss_;
};

}  // namespace lockstep::algos
