#include "algos/registry.h"

#include "algos/a2c.h"
#include "algos/a3c.h"
#include "algos/ddpg.h"
#include "algos/dqn.h"
#include "algos/on_policy_trainer.h"
#include "algos/ppo.h"
#include "algos/sac.h"
#include "algos/tabular.h"
#include "algos/trpo.h"
#include "engine/error.h"

namespace lockstep::algos {
namespace {

// The log rows (named metrics) of each algorithm's updates.
void ppo_metrics(const UpdateStats& u, std::vector<double>& out) {
  out = {u.lr, u.policy_loss, u.value_loss, u.entropy, u.approx_kl, u.clip_fraction, u.grad_norm};
}
void a2c_metrics(const UpdateStats& u, std::vector<double>& out) {
  out = {u.lr, u.policy_loss, u.value_loss, u.entropy, u.grad_norm};
}
void trpo_metrics(const UpdateStats& u, std::vector<double>& out) {
  out = {u.lr,         u.surrogate,  u.improvement, u.approx_kl,
         u.backtracks, u.value_loss, u.entropy,     u.grad_norm};
}

template <class Algo, class Config>
std::unique_ptr<AlgorithmConfig> on_policy(std::vector<std::string> names,
                                           void (*metrics)(const UpdateStats&,
                                                           std::vector<double>&)) {
  return std::make_unique<OnPolicyAlgorithmConfig<Algo, Config>>(std::move(names), metrics);
}

const Algorithm kAlgorithms[] = {
    {"ppo", "Proximal Policy Optimization (CleanRL's ppo.py semantics)",
     [] {
       return on_policy<Ppo, PpoConfig>({"lr", "policy_loss", "value_loss", "entropy", "approx_kl",
                                         "clip_fraction", "grad_norm"},
                                        &ppo_metrics);
     }},
    {"a2c", "synchronous advantage actor-critic (SB3's defaults)",
     [] {
       return on_policy<A2c, A2cConfig>({"lr", "policy_loss", "value_loss", "entropy", "grad_norm"},
                                        &a2c_metrics);
     }},
    {"a3c",
     "A3C (the book's chapter 6) with a deterministic schedule: W workers, gradients applied in "
     "(round, worker) order, rollouts reading the global network S gradients behind",
     &new_a3c_config},
    {"trpo",
     "Trust Region Policy Optimization (SB3-contrib's TRPO semantics): conjugate gradient on "
     "exact Fisher-vector products, a KL-bounded line search",
     [] {
       return on_policy<Trpo, TrpoConfig>({"lr", "surrogate", "improvement", "kl", "backtracks",
                                           "value_loss", "entropy", "grad_norm"},
                                          &trpo_metrics);
     }},
    {"dqn",
     "batched DQN (CleanRL's dqn.py semantics) and Rainbow's parts: Double, dueling, n-step, "
     "prioritised replay, C51, noisy nets",
     &new_dqn_config},
    {"ddpg",
     "DDPG (CleanRL's ddpg_continuous_action.py semantics; the book's chapters 5 and 8): "
     "Gaussian, Ornstein-Uhlenbeck or no exploration noise",
     [] { return new_ddpg_config(); }},
    {"td3",
     "TD3 (CleanRL's td3_continuous_action.py semantics): DDPG with twin critics, target policy "
     "smoothing and delayed actor updates",
     &new_td3_config},
    {"sac",
     "SAC (SB3's sac.py semantics): a tanh-squashed Gaussian actor, twin critics and automatic "
     "entropy tuning",
     &new_sac_config},
    {"tabular", "the book's tabular TD methods, batched over independent agents",
     &new_tabular_config},
};

}  // namespace

std::span<const Algorithm> algorithms() {
  return kAlgorithms;
}

const Algorithm& find_algorithm(std::string_view name) {
  std::string known;
  for (const Algorithm& a : kAlgorithms) {
    if (a.name == name) return a;
    known += (known.empty() ? "" : ", ") + std::string(a.name);
  }
  throw InputError("unknown algorithm '" + std::string(name) + "' (known: " + known + ")");
}

}  // namespace lockstep::algos
