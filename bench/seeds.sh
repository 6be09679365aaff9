#!/usr/bin/env bash
# A preset on seeds no test uses (1001, 1002, ...), two runs at a time (one
# thread each), each then evaluated greedily; prints every seed's evaluation
# and training figures, the mean and the worst seed.
# Usage: bench/seeds.sh PRESET [N] [path/to/lockstep] [--set KEY=VALUE ...]
# FIRST_SEED=2001 bench/seeds.sh ...: another block of seeds (default 1001).
set -euo pipefail
PRESET=${1:?usage: bench/seeds.sh PRESET [N] [lockstep] [--set ...]}
N=${2:-10}
B=${3:-build/release/bin/lockstep}
shift $(( $# < 3 ? $# : 3 ))
WORK=$(mktemp -d /tmp/lockstep-seeds.XXXXXX)
# The runs are this script's own folder; nothing else is removed.
trap 'rm -rf "$WORK"' EXIT
run() {  # run SEED: train, then evaluate over 100 episodes
  local seed=$1 dir="$WORK/seed$1"
  shift
  "$B" train "$PRESET" --out "$dir" --threads 1 --set seed="$seed" "$@" > "$dir.log" 2>&1
  "$B" eval "$dir" --episodes 100 --deterministic --json > "$dir.eval.json"
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
seeds=()
FIRST=${FIRST_SEED:-1001}
for ((k = 0; k < N; k++)); do seeds+=($((FIRST + k))); done
for ((k = 0; k < N; k += 2)); do
  run "${seeds[k]}" "$@" &
  if ((k + 1 < N)); then run "${seeds[k + 1]}" "$@" & fi
  wait
done
python3 - "$PRESET" "$WORK" "${seeds[@]}" <<'PY'
import json, sys
preset, work, seeds = sys.argv[1], sys.argv[2], sys.argv[3:]
rows = []
for s in seeds:
    summary = json.load(open(f"{work}/seed{s}/summary.json"))
    evaluation = json.load(open(f"{work}/seed{s}.eval.json"))
    rows.append((s, evaluation["mean_return"], summary))
print(f"| {preset} seed | greedy return (100 episodes) | training steps | seconds | steps to threshold | seconds to threshold |")
print("|---|---|---|---|---|---|")
for s, ret, m in rows:
    fmt = lambda v, f: "-" if v is None else f.format(v)
    print(f"| {s} | {ret:.1f} | {m['steps']} | {m['wall_seconds']:.1f} | "
          f"{fmt(m['steps_to_threshold'], '{}')} | {fmt(m['seconds_to_threshold'], '{:.1f}')} |")
returns = [r for _, r, _ in rows]
worst = min(rows, key=lambda r: r[1])
print(f"mean {sum(returns) / len(returns):.1f}, worst {worst[1]:.1f} (seed {worst[0]}), "
      f"{len(returns)} seeds")
PY
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
