#include "runner/verify.h"

#include <memory>
#include <vector>

#include "engine/error.h"
#include "io/hdf5.h"
#include "runner/run_files.h"
#include "runner/session.h"

namespace lockstep::runner {
namespace fs = std::filesystem;
namespace {

// Compares each iteration's state digest and log (its row and the episodes
// that ended in it, through the log digest chain) with the stored run.
class ChainCheck {
 public:
  ChainCheck(const std::vector<LogRow>& chain, const RunLog& stored, uint64_t start)
      : chain_(chain), log_chain_(log_chain(stored)) {
    if (start > 0) previous_log_ = log_chain_[start - 1];
  }
  void on_iteration(algos::Trainer& trainer) {
    const size_t k = static_cast<size_t>(trainer.iteration() - 1);
    if (k >= chain_.size()) return;
    previous_log_ = log_digest(previous_log_, trainer.iteration(), trainer.steps(),
                               trainer.metrics(), trainer.episodes());
    const algos::StateDigest digest = trainer.digest();
    if (!(digest == chain_[k].digest)) {
      first_bad_ = trainer.iteration();
      bad_digest_ = digest;
    } else if (!(previous_log_ == log_chain_[k])) {
      first_bad_ = trainer.iteration();
      log_differs_ = true;
    }
    last_ = trainer.iteration();
  }
  bool done() const { return first_bad_ != 0 || last_ >= chain_.size(); }
  uint64_t first_bad() const { return first_bad_; }
  bool log_differs() const { return log_differs_; }
  uint64_t last() const { return last_; }
  const algos::StateDigest& bad_digest() const { return bad_digest_; }

 private:
  const std::vector<LogRow>& chain_;
  const std::vector<Digest128> log_chain_;
  Digest128 previous_log_;
  uint64_t first_bad_ = 0, last_ = 0;
  bool log_differs_ = false;
  algos::StateDigest bad_digest_;
};

std::string differing_parts(const algos::StateDigest& rerun, const algos::StateDigest& stored) {
  std::string parts;
  auto add = [&](const char* name, const Digest128& x, const Digest128& y) {
    if (!(x == y))
      parts += std::string(parts.empty() ? "" : "; ") + name + ": re-run " + x.hex() + ", stored " +
               y.hex();
  };
  add("parameters", rerun.parameters, stored.parameters);
  add("optimizer", rerun.optimizer, stored.optimizer);
  add("environment", rerun.environment, stored.environment);
  add("rng", rerun.rng, stored.rng);
  if (parts.empty()) add("the whole-state digest only", rerun.total, stored.total);
  return parts;
}

}  // namespace

VerifyResult verify(const VerifyOptions& o) {
  const StoredRun run = open_run(o.run);
  const io::H5Reader run_file((o.run / "run.h5").string());
  require_this_isa(run_file, "verify");
  const RunLog stored = read_log(run_file);
  ThreadPool pool(o.threads);
  const std::unique_ptr<algos::Trainer> trainer = make_trainer(*run.algorithm, run.config, pool);
  std::vector<LogRow> chain = stored.updates;
  if (o.until_step)
    while (!chain.empty() && chain.back().steps > o.until_step) chain.pop_back();
  uint64_t start = 0;
  if (!o.from_checkpoint.empty()) {
    const fs::path path = find_checkpoint(o.run, o.from_checkpoint);
    load_checkpoint(o.run, path, trainer->state(), StateScope::Whole);
    start = trainer->iteration();
    if (start == 0 || start > stored.updates.size())
      throw InputError(path.string() + ": its update " + std::to_string(start) +
                       " is not in the run's digest chain");
    const algos::StateDigest loaded = trainer->digest();
    if (!(loaded == stored.updates[start - 1].digest))
      return {false, "checkpoint " + path.filename().string() + " does not match the run: update " +
                         std::to_string(start) + " differs (" +
                         differing_parts(loaded, stored.updates[start - 1].digest) + ")"};
  }
  if (start >= chain.size())
    return {true,
            "reproduced 0 updates (nothing after update " + std::to_string(start) + " to check)"};
  ChainCheck check(chain, stored, start);
  while (trainer->more(0) && !check.done()) {
    trainer->iterate();
    check.on_iteration(*trainer);
  }
  if (check.log_differs())
    return {false, "update " + std::to_string(check.first_bad()) +
                       " differs from the run (log: its row in updates/ or the episodes that "
                       "ended in it; the state digests agree)"};
  if (check.first_bad())
    return {false, "update " + std::to_string(check.first_bad()) + " differs from the run (" +
                       differing_parts(check.bad_digest(), chain[check.first_bad() - 1].digest) +
                       ")"};
  if (check.last() < chain.size())
    return {false, "the run's chain has " + std::to_string(chain.size()) +
                       " updates, the re-run stopped after " + std::to_string(check.last())};
  return {true, "reproduced " + std::to_string(chain.size() - start) + " updates (" +
                    std::to_string(start + 1) + " to " + std::to_string(chain.size()) + ") with " +
                    std::to_string(pool.threads()) + " threads"};
}

}  // namespace lockstep::runner
