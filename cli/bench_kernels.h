#pragma once
// `lockstep bench kernels`: forward+backward throughput of the networks the
// algorithms use, and a fused layer's forward pass against the same layer
// written as separate Eigen expressions.
#include <string>
#include <vector>

namespace lockstep::cli {

struct KernelBenchResult {
  std::string name;
  size_t batch = 0;
  double samples_per_s = 0;
  double gflops = 0;
  double baseline_samples_per_s = 0;  // 0: no baseline for this case
};

// Runs every case for at least `seconds` each (after a warm-up).
std::vector<KernelBenchResult> run_bench_kernels(int threads, double seconds);

// This machine's peak float32 FMA rate for `threads` cores, in GFLOP/s:
// cores x clock x 2 FMA pipes x 8 float lanes (AVX2) x 2 FLOP per FMA; the
// clock is /proc/cpuinfo's "cpu MHz" of the first core.
double peak_gflops(int threads);
// The same, measured: independent AVX2 FMA chains on `threads` threads.
double measured_fma_gflops(int threads);
// /proc/loadavg's 1, 5 and 15 minute figures, which every benchmark reports.
std::string load_average();

}  // namespace lockstep::cli
