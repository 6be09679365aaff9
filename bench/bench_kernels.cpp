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

int main(int argc, char** argv) {
  // The same networks as `lockstep bench kernels` (kernels::bench_networks).
  for (const BenchNetwork& n : bench_networks())
    benchmark::RegisterBenchmark(
        (n.name + " b" + std::to_string(n.batch)).c_str(),
        [n](benchmark::State& state) { forward_backward(state, n.spec, n.batch, n.shard); })
        ->ArgName("threads")
        ->Arg(1)
        ->Arg(2)
        ->UseRealTime();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
