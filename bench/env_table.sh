#!/usr/bin/env bash
# Prints the environment throughput table of bench/RESULTS.md: every env and
# physics mode at 1 and 2 threads, side by side in one run, median of 5.
# Usage: bench/env_table.sh [path/to/lockstep] [num_envs] [steps]
set -euo pipefail
B=${1:-build/release/bin/lockstep}
N=${2:-4096}
S=${3:-3000}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo
echo "| env | physics | N | 1 thread (steps/s) | 2 threads (steps/s) | 2T / 1T | ns/step (1T) | digest (1T = 2T) |"
echo "|---|---|---|---|---|---|---|---|"
for env in CartPole-v1 MountainCar-v0 MountainCarContinuous-v0 Pendulum-v1 Acrobot-v1; do
  for physics in exact fast; do
    [ "$physics" = fast ] && case $env in MountainCar*) continue;; esac
    one=$($B bench env "$env" --num-envs "$N" --threads 1 --steps "$S" --physics "$physics" --repeat 5 --json)
    two=$($B bench env "$env" --num-envs "$N" --threads 2 --steps "$S" --physics "$physics" --repeat 5 --json)
    python3 - "$env" "$physics" "$N" "$one" "$two" <<'PY'
import json, sys
env, physics, n, one, two = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4]), json.loads(sys.argv[5])
same = "yes" if one["digest"] == two["digest"] else "NO"
print(f"| {env} | {physics} | {n} | {one['steps_per_s']/1e6:.1f}M | {two['steps_per_s']/1e6:.1f}M | "
      f"{two['steps_per_s']/one['steps_per_s']:.2f} | {one['ns_per_step']:.1f} | {same} |")
PY
  done
done
echo
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
