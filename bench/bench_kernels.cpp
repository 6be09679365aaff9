// Google Benchmark: forward + backward of the networks the algorithms use, at
// 1 and 2 threads side by side (`lockstep bench kernels` runs the same shapes
// and adds the fused-vs-unfused comparison and GFLOP/s).
#include <benchmark/benchmark.h>

#include "engine/thread_pool.h"
#include "kernels/network.h"

using namespace lockstep;
using namespace lockstep::kernels;

static void forward_backward(benchmark::State& state, NetSpec spec, size_t batch, size_t shard) {
  ThreadPool pool(static_cast<int>(state.range(0)));
  Network net(spec, batch, shard, 1);
  std::vector<float> x(batch * net.input_size(), 0.1f), d(batch * net.output_size(), 0.01f);
  for (auto _ : state) {
    net.forward(pool, x.data(), batch);
    net.backward(pool, d.data());
    benchmark::DoNotOptimize(net.grads().data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * batch));
  state.counters["GFLOP/s"] =
      benchmark::Counter(net.flops_per_sample(true) * static_cast<double>(batch),
                         benchmark::Counter::kIsIterationInvariantRate);
}

BENCHMARK_CAPTURE(forward_backward, ppo_actor_b4096,
                  mlp_spec("net", 4, {64, 64}, 2, Activation::Tanh), 4096, 256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, ppo_critic_b4096,
                  mlp_spec("net", 4, {64, 64}, 1, Activation::Tanh), 4096, 256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, a3c_b4096, mlp_spec("net", 8, {256, 128}, 4, Activation::ELU),
                  4096, 256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, minatar_b32, minatar_spec("minatar", 4, 3), 32, 32)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, minatar_b256, minatar_spec("minatar", 4, 3), 256, 64)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();

BENCHMARK_MAIN();
