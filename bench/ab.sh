#!/usr/bin/env bash
# Two builds of lockstep side by side: per round A 1T, A 2T, B 1T, B 2T of
# `bench env`, interleaved so that both see the same minutes of this VM, and
# the ratios B / A. The JSON goes to files and is read afterwards (a reader
# started during a run would take the other core).
# Usage: bench/ab.sh OLD_LOCKSTEP NEW_LOCKSTEP [rounds] [env] [physics] [num_envs] [steps]
set -euo pipefail
A=$1
B=$2
R=${3:-4}
ENV=${4:-CartPole-v1}
P=${5:-exact}
N=${6:-4096}
S=${7:-3000}
DIR=$(mktemp -d)
trap 'rm -rf "$DIR"' EXIT
run() {  # run BINARY THREADS OUT
  "$1" bench env "$ENV" --physics "$P" --num-envs "$N" --steps "$S" --threads "$2" \
    --repeat 3 --no-digest --json > "$3"
}
echo "$ENV ($P), N = $N, $S steps; load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for _ in $(seq "$R"); do
  run "$A" 1 "$DIR/a1"
  run "$A" 2 "$DIR/a2"
  run "$B" 1 "$DIR/b1"
  run "$B" 2 "$DIR/b2"
  python3 - "$DIR" <<'PY'
import json, sys
rate = {k: json.load(open(f"{sys.argv[1]}/{k}"))["steps_per_s"] / 1e6 for k in ("a1", "a2", "b1", "b2")}
print(f"A 1T {rate['a1']:.1f}M 2T {rate['a2']:.1f}M ({rate['a2'] / rate['a1']:.2f}x) | "
      f"B 1T {rate['b1']:.1f}M 2T {rate['b2']:.1f}M ({rate['b2'] / rate['b1']:.2f}x) | "
      f"B / A: 1T {rate['b1'] / rate['a1']:.3f}, 2T {rate['b2'] / rate['a2']:.3f}")
PY
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
