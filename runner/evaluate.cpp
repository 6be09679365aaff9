#include "runner/evaluate.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "engine/error.h"
#include "envs/registry.h"
#include "runner/run_files.h"
#include "runner/session.h"

namespace lockstep::runner {

EvalResult evaluate(const EvalOptions& o) {
  if (o.episodes < 1) throw InputError("--episodes must be at least 1");
  const StoredRun run = open_run(o.run);
  // The run's seed (or --seed) with evaluation's own stream purposes: states
  // and draws the training never saw.
  const uint64_t seed = o.seed >= 0 ? static_cast<uint64_t>(o.seed) : run.algorithm->seed();
  ThreadPool pool(o.threads);
  const std::unique_ptr<algos::Actor> actor =
      run.algorithm->actor(pool, o.episodes, seed, algos::ActorUse::Evaluation);
  if (o.policy != "latest" && o.policy != "heuristic")
    throw InputError("--policy must be latest or heuristic, got '" + o.policy + "'");
  const envs::HeuristicPolicy heuristic =
      o.policy == "heuristic" ? envs::find_heuristic(actor->env_spec().id) : nullptr;
  if (!heuristic)
    load_checkpoint(o.run, find_checkpoint(o.run), actor->checkpoint_buffers(), StateScope::Part);
  WrappedVectorEnv& env = actor->env();
  // Progress measures, read from the state each instance ended its episode in.
  const std::vector<std::string>& progress = envs::find_env(actor->env_spec().id).progress;
  std::vector<BufferView> progress_state;
  if (!progress.empty() && env.keep_final_state())
    for (const std::string& name : progress)
      for (const BufferView& b : env.final_physics_state())
        if (b.name == name && b.count == o.episodes) progress_state.push_back(b);
  std::vector<std::vector<double>> progress_at_end(progress_state.size(),
                                                   std::vector<double>(o.episodes, 0.0));
  actor->reset();
  const bool discrete = actor->env_spec().action_space.is_discrete();
  const size_t d = env.obs_dim(), ad = env.action_dim();
  std::vector<int32_t> int_actions(discrete ? o.episodes : 0);
  std::vector<float> float_actions(discrete ? 0 : o.episodes * env.action_dim());
  std::vector<uint8_t> done(o.episodes, 0);
  std::vector<algos::EpisodeRecord> first(o.episodes);
  size_t remaining = o.episodes;
  const uint64_t max_steps =
      env.max_episode_steps() > 0 ? static_cast<uint64_t>(env.max_episode_steps()) : 100000;
  for (uint64_t step = 0; remaining > 0 && step < max_steps; ++step) {
    if (heuristic) {
      envs::act_heuristic(heuristic, env.observations(), o.episodes, d, ad, int_actions,
                          float_actions);
    } else {
      actor->draw_actions(step, o.deterministic, int_actions, float_actions);
    }
    if (discrete)
      actor->step(std::span<const int32_t>(int_actions));
    else
      actor->step(std::span<const float>(float_actions));
    for (const EpisodeEnd& e : env.finished_episodes())
      if (!done[e.instance]) {
        done[e.instance] = 1;
        first[e.instance] = {(step + 1) * o.episodes, e.instance, e.length, e.episode_return,
                             e.terminated};
        for (size_t c = 0; c < progress_state.size(); ++c)
          progress_at_end[c][e.instance] = element_as_double(progress_state[c], e.instance);
        --remaining;
      }
  }
  if (remaining > 0)
    throw InputError("eval: " + std::to_string(remaining) + " episodes did not end within " +
                     std::to_string(max_steps) + " steps");
  EvalResult r;
  r.env_id = actor->env_spec().id;
  r.episodes = o.episodes;
  r.seed = seed;
  double sum = 0, sum_sq = 0, length = 0;
  r.min_return = first[0].episode_return;
  r.max_return = first[0].episode_return;
  for (const auto& e : first) {
    sum += e.episode_return;
    r.min_return = std::min(r.min_return, e.episode_return);
    r.max_return = std::max(r.max_return, e.episode_return);
    length += e.length;
    r.terminated += e.terminated;
  }
  const double n = static_cast<double>(o.episodes);
  r.mean_return = sum / n;
  for (const auto& e : first)
    sum_sq += (e.episode_return - r.mean_return) * (e.episode_return - r.mean_return);
  r.std_return = std::sqrt(sum_sq / n);
  r.mean_length = length / n;
  for (size_t c = 0; c < progress_state.size(); ++c) {
    const std::vector<double>& v = progress_at_end[c];
    double total = 0;
    for (double x : v) total += x;
    r.progress.push_back({progress_state[c].name, total / n, *std::min_element(v.begin(), v.end()),
                          *std::max_element(v.begin(), v.end())});
  }
  return r;
}

}  // namespace lockstep::runner
