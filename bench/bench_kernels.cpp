// Google Benchmark: forward + backward of the networks the algorithms use, at
// 1 and 2 threads side by side (`lockstep bench kernels` runs the same shapes
// and adds the fused-vs-unfused comparison and GFLOP/s).
#include <benchmark/benchmark.h>

#include "engine/thread_pool.h"
#include "kernels/network.h"

using namespace lockstep;
using namespace lockstep::kernels;

static NetSpec mlp(size_t in, std::vector<size_t> hidden, size_t out, Activation act) {
  NetSpec spec;
  spec.input_shape = {in};
  for (size_t h : hidden) {
    LayerSpec l;
    l.units = h;
    l.activation = act;
    spec.layers.push_back(l);
  }
  LayerSpec head;
  head.units = out;
  spec.layers.push_back(head);
  return spec;
}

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

static NetSpec minatar() {
  NetSpec spec = mlp(0, {128}, 3, Activation::ReLU);
  spec.input_shape = {10, 10, 4};
  LayerSpec conv;
  conv.kind = LayerSpec::Kind::Conv2d;
  conv.units = 16;
  conv.kernel = 3;
  conv.activation = Activation::ReLU;
  spec.layers.insert(spec.layers.begin(), conv);
  return spec;
}

BENCHMARK_CAPTURE(forward_backward, ppo_actor_b4096, mlp(4, {64, 64}, 2, Activation::Tanh), 4096,
                  256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, ppo_critic_b4096, mlp(4, {64, 64}, 1, Activation::Tanh), 4096,
                  256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, a3c_b4096, mlp(8, {256, 128}, 4, Activation::ELU), 4096, 256)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, minatar_b32, minatar(), 32, 32)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, minatar_b256, minatar(), 256, 64)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->UseRealTime();

BENCHMARK_MAIN();
