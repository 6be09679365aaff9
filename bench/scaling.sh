#!/usr/bin/env bash
# Two-thread scaling of `lockstep bench env` against what this machine's two
# cores can do: each core's one-thread rate (pinned with taskset), their sum
# (the ceiling for two threads), and the two-thread rate, side by side.
# Usage: bench/scaling.sh [path/to/lockstep] [env] [num_envs] [steps] [physics]
set -euo pipefail
B=${1:-build/release/bin/lockstep}
ENV=${2:-CartPole-v1}
N=${3:-4096}
S=${4:-3000}
P=${5:-exact}
OUT=$(mktemp)
trap 'rm -f "$OUT"' EXIT
# rate THREADS [CPU]: steps/s, pinned to CPU when given. The JSON goes to a
# file and is read afterwards: a `| python3` reader would start up on the
# other core while the benchmark runs (it cost the two-thread figure 30-50%).
rate() {
  local pin=()
  [ $# -gt 1 ] && pin=(taskset -c "$2")
  "${pin[@]}" "$B" bench env "$ENV" --num-envs "$N" --steps "$S" --physics "$P" --threads "$1" \
    --repeat 5 --no-digest --json > "$OUT"
  python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["steps_per_s"])' "$OUT"
}
echo "| env | physics | N | 1T core 0 | 1T core 1 | slower/faster | 2T | 2T / faster 1T | ceiling (sum / faster) | 2T / sum |"
echo "|---|---|---|---|---|---|---|---|---|---|"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
c0=$(rate 1 0)
c1=$(rate 1 1)
two=$(rate 2)
python3 - "$ENV" "$P" "$N" "$c0" "$c1" "$two" <<'PY'
import sys
env, physics, n = sys.argv[1:4]
c0, c1, two = map(float, sys.argv[4:7])
best = max(c0, c1)
print(f"| {env} | {physics} | {n} | {c0/1e6:.1f}M | {c1/1e6:.1f}M | {min(c0, c1)/best:.2f} | "
      f"{two/1e6:.1f}M | {two/best:.2f} | {(c0 + c1)/best:.2f} | {two/(c0 + c1):.2f} |")
PY
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
