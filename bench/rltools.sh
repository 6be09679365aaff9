#!/usr/bin/env bash
# lockstep's `_rltools` presets against RLtools' zoo (the same settings),
# side by side in one run: each round times RLtools (1 thread, pinned to core
# 0), lockstep on 1 thread (pinned to core 0) and lockstep on 2 threads, for
# TD3 and SAC on Pendulum-v1, 20k steps. RLtools is a benchmark here, not a
# dependency: give the path of an RLtools checkout (git clone
# https://github.com/rl-tools/rl-tools; we measured commit 9acdf5c8); it is
# built into a temporary folder with OpenBLAS (apt install libopenblas-dev).
# Usage: bench/rltools.sh RLTOOLS_DIR [rounds] [path/to/lockstep]
set -euo pipefail
RLT=${1:?usage: bench/rltools.sh RLTOOLS_DIR [rounds] [lockstep]}
ROUNDS=${2:-3}
B=${3:-build/release/bin/lockstep}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
for algo in TD3 SAC; do
  # RLtools' own "bare bones" build (src/rl/zoo/README.md) in benchmark mode.
  g++ -I "$RLT/include" "$RLT"/src/rl/zoo/zoo*.cpp -std=c++17 -Ofast -march=native \
    -DRL_TOOLS_BACKEND_ENABLE_OPENBLAS -DRL_TOOLS_RL_ZOO_BENCHMARK \
    -DRL_TOOLS_RL_ZOO_ALGORITHM_$algo -DRL_TOOLS_RL_ZOO_ENVIRONMENT_PENDULUM_V1 \
    -o "$WORK/zoo_${algo,,}" -lopenblas
done
export OPENBLAS_NUM_THREADS=1
seconds() {  # wall seconds of a command, its output into $WORK/out
  local start end
  start=$(date +%s.%N)
  "$@" > "$WORK/out" 2>&1
  end=$(date +%s.%N)
  python3 -c "print(f'{$end - $start:.2f}')"
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "| round | algo | RLtools 1T | return | lockstep 1T | ratio | lockstep 2T | ratio | greedy return (100 episodes) |"
echo "|---|---|---|---|---|---|---|---|---|"
for round in $(seq 1 "$ROUNDS"); do
  for algo in td3 sac; do
    rlt=$(cd "$WORK" && rm -rf experiments && seconds taskset -c 0 "./zoo_$algo")
    rlt_return=$(grep -o "Mean return: [-0-9.]*" "$WORK/out" | tail -1 | cut -d' ' -f3)
    rm -rf "$WORK/run1" "$WORK/run2"
    one=$(seconds taskset -c 0 "$B" train "configs/$algo/pendulum_rltools.toml" --out "$WORK/run1" --threads 1)
    two=$(seconds "$B" train "configs/$algo/pendulum_rltools.toml" --out "$WORK/run2" --threads 2)
    greedy=$("$B" eval "$WORK/run1" --episodes 100 --deterministic | grep -o "return [-0-9.]*" | cut -d' ' -f2)
    python3 -c "print(f'| $round | $algo | $rlt s | $rlt_return | $one s | {$one / $rlt:.2f} | $two s | {$two / $rlt:.2f} | $greedy |')"
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
