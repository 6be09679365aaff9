// A3C, read top to bottom: validate; build the global network, its Adam and
// the version ring, and W workers (instances, a local network, a rollout);
// then rounds: in waves of S + 1 workers, each loads the parameter version
// its schedule names, collects T steps and forms the actor-critic loss's
// gradient (A2C's, algos/a2c.h); the wave's gradients are then applied to the
// global network one by one, in worker order, each giving the next version.
#include "algos/a3c.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "algos/on_policy_trainer.h"
#include "engine/error.h"
#include "engine/rng.h"

namespace lockstep::algos {

void validate(const A3cConfig& c) {
  A3cConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  if (c.staleness >= c.workers)
    throw InputError("key 'a3c.staleness' (" + std::to_string(c.staleness) +
                     ") must be below 'a3c.workers' (" + std::to_string(c.workers) +
                     "): a rollout cannot miss more gradients than a round has");
  if (c.env.num_envs % c.workers != 0)
    throw InputError("key 'num_envs' (" + std::to_string(c.env.num_envs) +
                     ") must be a multiple of 'a3c.workers' (" + std::to_string(c.workers) + ")");
  validate(static_cast<const OnPolicyConfig&>(c), "a3c", c.steps_per_update() / c.workers);
}

namespace {
const A3cConfig& checked(const A3cConfig& c) {
  validate(c);
  return c;
}

// Worker w's streams: its own seed, so that no two workers' instances share
// a reset, sampling or noise stream (each worker numbers its instances from 0).
uint64_t worker_seed(uint64_t seed, size_t worker) {
  if (worker == 0) return seed;  // one worker: A2C's streams
  return splitmix64_mix(seed + 0x9E3779B97F4A7C15ull * (worker + 1));
}

EnvConfig worker_env(const A3cConfig& c) {
  return with_instances(c.env, c.env.num_envs / c.workers);
}
}  // namespace

struct A3c::Worker {
  Worker(const A3cConfig& c, ThreadPool& pool, size_t w)
      : instances(c.env.num_envs / c.workers),
        env(worker_env(c), pool, worker_seed(c.seed, w), true),
        agent(c.net, env.spec(), c.rollout_steps * instances, c.env.shard_size, c.seed),
        rollout(c.rollout_steps, instances, env.spec().observation_space.flat_size(),
                agent.action_dim(), agent.discrete()),
        params(agent.param_blocks()),
        grads(agent.grad_blocks()),
        shard_stats(ThreadPool::shard_count(c.rollout_steps * instances, c.env.shard_size)) {
    episodes.reserve(c.rollout_steps * instances);
    env.freeze_obs_stats();  // the global statistics' versions, as the parameters'
    env.reset();
  }
  size_t instances;
  OnPolicyEnv env;
  ActorCritic agent;  // the local copy: loaded from a version before each rollout
  Rollout rollout;
  std::vector<std::span<float>> params, grads;
  std::vector<ActorCriticShardStats> shard_stats;
  std::vector<EpisodeRecord> episodes;  // of its last rollout
  PhaseTimes times;
  UpdateStats stats;  // of its last gradient
};

A3c::A3c(const A3cConfig& config, ThreadPool& pool)
    : config_(checked(config)),
      pool_(pool),
      total_rounds_(config.total_steps / config.steps_per_update()),
      global_(config.net, observed_spec(config.env), 1, config.env.shard_size, config.seed),
      average_(global_.state_buffers(), config.eval_average_tau),
      global_params_(global_.param_blocks()),
      optimizer_(config.optim, global_params_, total_rounds_) {
  param_count_ = 0;
  for (const auto& block : global_params_) param_count_ += block.size();
  versions_.resize((config.staleness + 1) * param_count_);
  float* slot = versions_.data();  // version 0: the initial parameters
  for (const auto& block : global_params_) slot = std::copy(block.begin(), block.end(), slot);
  if (config.env.normalize_obs) {
    obs_stats_ = RunningMeanStd(observed_spec(config.env).observation_space.flat_size());
    obs_stats_versions_.assign(config.staleness + 1, obs_stats_);
  }
  for (size_t w = 0; w < config.workers; ++w)
    workers_.push_back(std::make_unique<Worker>(config_, pool, w));
  episodes_.reserve(config.steps_per_update());
}

A3c::~A3c() = default;

const EnvSpec& A3c::env_spec() const {
  return workers_.front()->env.spec();
}

double A3c::network_flops_done() const {
  double flops = global_.flops_done();
  for (const auto& worker : workers_) flops += worker->agent.flops_done();
  return flops;
}

bool A3c::more(uint64_t until_steps) const {
  return round() < total_rounds_ && (until_steps == 0 || steps() < until_steps) &&
         (config_.total_episodes == 0 || episodes_done() < config_.total_episodes);
}

void A3c::compute(size_t w, uint64_t application) {
  Worker& worker = *workers_[w];
  const uint64_t version = application > config_.staleness ? application - config_.staleness : 0;
  const float* slot = &versions_[(version % (config_.staleness + 1)) * param_count_];
  for (const auto& block : worker.params) {
    std::copy_n(slot, block.size(), block.begin());
    slot += block.size();
  }
  if (config_.env.normalize_obs)
    worker.env.use_obs_stats(obs_stats_versions_[version % (config_.staleness + 1)]);
  worker.episodes.clear();
  const uint64_t first_step = round() * config_.rollout_steps;  // the worker's own vector steps
  worker.env.collect(pool_, worker.agent, worker.rollout, first_step, config_.gamma,
                     worker.episodes, worker.times);
  {
    PhaseTimer timer(worker.times.advantages);
    compute_gae(worker.rollout, config_.gamma, config_.gae_lambda, pool_, config_.env.shard_size);
  }
  worker.stats = UpdateStats{};
  actor_critic_gradient(worker.agent, worker.rollout, config_, config_.sum_losses, pool_,
                        worker.times, worker.shard_stats, worker.stats);
  // The run's step numbers: application j covers steps [j T n, (j + 1) T n).
  const uint64_t rollout = config_.rollout_steps * worker.instances;
  for (EpisodeRecord& e : worker.episodes) {
    e.step = e.step - first_step * worker.instances + application * rollout;
    e.instance += static_cast<uint32_t>(w * worker.instances);
  }
}

void A3c::apply(size_t w, uint64_t application) {
  Worker& worker = *workers_[w];
  PhaseTimer timer(times_.optimizer);
  worker.stats.grad_norm = optimizer_.step(global_params_, worker.grads, round());
  float* slot = &versions_[((application + 1) % (config_.staleness + 1)) * param_count_];
  for (const auto& block : global_params_) slot = std::copy(block.begin(), block.end(), slot);
  if (config_.env.normalize_obs) {
    obs_stats_.merge(worker.env.gathered_obs_stats());
    worker.env.gathered_obs_stats().clear();
    obs_stats_versions_[(application + 1) % (config_.staleness + 1)].assign(obs_stats_);
  }
}

UpdateStats A3c::iterate() {
  const size_t workers = config_.workers, wave = config_.staleness + 1;
  episodes_.clear();
  UpdateStats stats;
  stats.lr = optimizer_.lr_at(round());
  for (size_t first = 0; first < workers; first += wave) {
    const size_t last = std::min(workers, first + wave);
    // The wave's rollouts read versions up to the round's first application
    // of the wave, all applied already: they run side by side.
    pool_.for_each_shard(last - first, 1, [&](size_t, size_t begin, size_t end) {
      for (size_t k = begin; k < end; ++k) compute(first + k, round() * workers + first + k);
    });
    for (size_t w = first; w < last; ++w) {
      apply(w, round() * workers + w);
      const Worker& worker = *workers_[w];
      episodes_.insert(episodes_.end(), worker.episodes.begin(), worker.episodes.end());
      stats.policy_loss += worker.stats.policy_loss;
      stats.value_loss += worker.stats.value_loss;
      stats.entropy += worker.stats.entropy;
      stats.grad_norm += worker.stats.grad_norm;
    }
  }
  const double n = static_cast<double>(workers);
  stats.policy_loss /= n;
  stats.value_loss /= n;
  stats.entropy /= n;
  stats.grad_norm /= n;
  const double optimizer_seconds = times_.optimizer;
  times_ = PhaseTimes{};  // the workers' phase times, summed (logging only)
  times_.optimizer = optimizer_seconds;
  for (const auto& worker : workers_) {
    const PhaseTimes& t = worker->times;
    times_.env += t.env;
    times_.forward += t.forward;
    times_.backward += t.backward;
    times_.sampling += t.sampling;
    times_.advantages += t.advantages;
    times_.loss += t.loss;
  }
  average_.update();
  counters_[1] += config_.steps_per_update();
  counters_[2] += episodes_.size();
  stats.update = ++counters_[0];
  stats.steps = steps();
  stats.digest = state_digest();
  return stats;
}

std::vector<BufferView> A3c::state_buffers() {
  std::vector<BufferView> views = global_.state_buffers();
  average_.append_state(views);
  for (const BufferView& v : optimizer_.state_buffers()) views.push_back(v);
  views.push_back(view_of("parameter_versions", versions_, StatePart::Parameters));
  if (config_.env.normalize_obs) {
    obs_stats_.append_state("obs_stats", views);  // the name evaluation loads
    for (size_t v = 0; v < obs_stats_versions_.size(); ++v)
      obs_stats_versions_[v].append_state("obs_stats_version" + std::to_string(v), views);
  }
  for (size_t w = 0; w < workers_.size(); ++w)
    for (BufferView v : workers_[w]->env.state_buffers()) {
      v.name = "worker" + std::to_string(w) + "_" + v.name;
      views.push_back(std::move(v));
    }
  views.push_back(view_of("counters", counters_, StatePart::Rng));
  return views;
}

StateDigest A3c::state_digest() {
  if (digest_views_.empty()) digest_views_ = state_buffers();  // the buffers never move
  return digest_of(digest_views_);
}

namespace {

class A3cTrainer final : public Trainer {
 public:
  A3cTrainer(const A3cConfig& config, ThreadPool& pool) : a3c_(config, pool) {}
  const EnvSpec& env_spec() const override { return a3c_.env_spec(); }
  bool more(uint64_t until_steps) const override { return a3c_.more(until_steps); }
  void iterate() override {
    last_ = a3c_.iterate();
    values_ = {last_.lr, last_.policy_loss, last_.value_loss, last_.entropy, last_.grad_norm};
  }
  uint64_t iteration() const override { return a3c_.round(); }
  uint64_t steps() const override { return a3c_.steps(); }
  uint64_t planned_iterations() const override { return a3c_.total_rounds(); }
  uint64_t steps_per_iteration() const override { return a3c_.config().steps_per_update(); }
  uint64_t episodes_done() const override { return a3c_.episodes_done(); }
  std::span<const EpisodeRecord> episodes() const override { return a3c_.episodes(); }
  const std::vector<std::string>& metric_names() const override { return names_; }
  std::span<const double> metrics() const override { return values_; }
  StateDigest digest() override {  // the last round's, unless a checkpoint was loaded since
    const bool fresh = last_.update > 0 && last_.update == a3c_.round();
    return fresh ? last_.digest : a3c_.state_digest();
  }
  std::vector<BufferView> state() override { return a3c_.state_buffers(); }
  Digest128 param_digest() const override { return const_cast<A3c&>(a3c_).global().param_digest(); }
  const PhaseTimes& times() const override { return a3c_.times(); }
  double network_flops_done() const override { return a3c_.network_flops_done(); }

 private:
  A3c a3c_;
  std::vector<std::string> names_{"lr", "policy_loss", "value_loss", "entropy", "grad_norm"};
  std::vector<double> values_ = std::vector<double>(5, 0.0);
  UpdateStats last_;
};

}  // namespace

std::unique_ptr<AlgorithmConfig> new_a3c_config() {
  // The global network's policy acts for eval and export, as PPO's and A2C's.
  return std::make_unique<ConfigOf<A3cConfig, A3cTrainer, OnPolicyActor>>();
}

}  // namespace lockstep::algos
