#include "runner/bench_train.h"

#include <algorithm>
#include <chrono>
#include <memory>
#include <optional>

#include "engine/error.h"
#include "runner/session.h"

namespace lockstep::runner {
namespace {

using Clock = std::chrono::steady_clock;

// Reads, and with `set` replaces, the whole-number key `key` of any config.
class WholeNumberKey final : public config::FieldVisitor {
 public:
  WholeNumberKey(std::string key, std::optional<uint64_t> set) : key_(std::move(key)), set_(set) {}
  using FieldVisitor::operator();
  void field(const std::string& k, uint64_t& v, const char*, const config::Range&) override {
    if (k != key_) return;
    if (set_) v = *set_;
    value = v;
  }
  void field(const std::string&, double&, const char*, const config::Range&) override {}
  void field(const std::string&, int&, const char*, const config::Range&) override {}
  void field(const std::string&, bool&, const char*) override {}
  void field(const std::string&, std::string&, const char*, const config::OneOf&) override {}
  void field(const std::string&, std::vector<uint64_t>&, const char*) override {}
  void field(const std::string&, std::vector<double>&, const char*) override {}
  void field(const std::string&, std::vector<std::pair<int, int>>&, const char*) override {}
  std::optional<uint64_t> value;

 private:
  std::string key_;
  std::optional<uint64_t> set_;
};

}  // namespace

BenchTrainResult bench_train(io::Config& config, const BenchTrainOptions& o) {
  if (o.updates < 1) throw InputError("--updates must be at least 1");
  // Room for a warm-up of up to 1000 iterations when --warmup-seconds asks
  // for more than --warmup (the timings only; no result of the run is kept).
  constexpr size_t kMaxTimedWarmup = 1000;
  const std::string algo = read_algo(config);
  const auto c = read_algorithm_config(config, algo);
  ThreadPool pool(o.threads);
  // The budget: the warm-up and the timed iterations (total_steps set to
  // them), where iterations have a fixed number of steps.
  const uint64_t per_iteration = make_trainer(*c, config, pool)->steps_per_iteration();
  if (per_iteration) {
    WholeNumberKey total("total_steps",
                         per_iteration * (std::max(o.warmup_updates, kMaxTimedWarmup) + o.updates));
    c->visit(total);
    if (!total.value) throw InputError(config.source() + ": bench train needs a total_steps key");
    try {
      c->validate();
    } catch (const InputError& e) {
      throw InputError(config.source() + ": " + e.what());
    }
  }
  const std::unique_ptr<algos::Trainer> trainer = make_trainer(*c, config, pool);
  WholeNumberKey num_envs("num_envs", std::nullopt);
  c->visit(num_envs);
  auto iterate = [&] {
    if (!trainer->more(0))
      throw InputError(config.source() + ": the run ends after " +
                       std::to_string(trainer->iteration()) +
                       " iterations, before the benchmark's warm-up and timed ones");
    trainer->iterate();
  };
  BenchTrainResult r;
  r.algo = algo;
  r.env_id = trainer->env_spec().id;
  r.num_envs = num_envs.value.value_or(0);
  r.threads = pool.threads();
  const auto warmup_start = Clock::now();
  while (r.warmup_updates < o.warmup_updates ||
         (r.warmup_updates < kMaxTimedWarmup &&
          std::chrono::duration<double>(Clock::now() - warmup_start).count() < o.warmup_seconds)) {
    iterate();
    ++r.warmup_updates;
  }
  const algos::PhaseTimes before = trainer->times();
  const uint64_t steps_before = trainer->steps();
  const double flops_before = trainer->network_flops_done();
  const auto start = Clock::now();
  for (size_t k = 0; k < o.updates; ++k) iterate();
  r.wall_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  r.updates = o.updates;
  const algos::PhaseTimes& after = trainer->times();
  r.phase_shares = {{"env", after.env - before.env},
                    {"forward", after.forward - before.forward},
                    {"backward", after.backward - before.backward},
                    {"optimizer", after.optimizer - before.optimizer},
                    {"sampling", after.sampling - before.sampling},
                    {"advantages", after.advantages - before.advantages},
                    {"shuffle", after.shuffle - before.shuffle},
                    {"loss", after.loss - before.loss}};
  double timed = 0;
  for (auto& [phase, seconds] : r.phase_shares) {
    timed += seconds;
    seconds /= r.wall_seconds;
  }
  r.untimed_share = (r.wall_seconds - timed) / r.wall_seconds;
  const double network_seconds =
      (after.forward - before.forward) + (after.backward - before.backward);
  r.network_gflop = (trainer->network_flops_done() - flops_before) * 1e-9;
  if (r.network_gflop > 0 && network_seconds > 0)
    r.network_gflops = r.network_gflop / network_seconds;
  r.steps = static_cast<double>(trainer->steps() - steps_before);
  r.steps_per_second = r.steps / r.wall_seconds;
  return r;
}

}  // namespace lockstep::runner
