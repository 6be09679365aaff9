#!/usr/bin/env python3
"""Trains a preset with one seed through the command line, as a user does, and
checks what it learned: the mean return of the last 100 training episodes
(from --json-summary) and, optionally, a deterministic evaluation on fresh
seeds (`lockstep eval --json`)."""
import argparse
import json
import shutil
import subprocess
import sys
import tempfile


def main():
    p = argparse.ArgumentParser()
    p.add_argument("lockstep")
    p.add_argument("config")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--min-return", type=float, help="final mean return of the last 100 episodes")
    p.add_argument("--eval-min-return", type=float)
    p.add_argument("--eval-max-return", type=float,
                   help="e.g. SARSA's safe route on the cliff walk: longer than the edge's")
    p.add_argument("--eval-min-terminated", type=float,
                   help="share of evaluation episodes that terminate (MountainCar: reach the flag)")
    p.add_argument("--set", action="append", default=[])
    args = p.parse_args()
    work = tempfile.mkdtemp(prefix="lockstep-learning-")
    try:
        run, summary_path = f"{work}/run", f"{work}/summary.json"
        cmd = [args.lockstep, "train", args.config, "--seed", str(args.seed), "--out", run,
               "--json-summary", summary_path]
        for s in args.set:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        summary = json.load(open(summary_path))
        print(f"{args.config} seed {args.seed}: {summary['steps']} steps, "
              f"{summary['wall_seconds']:.2f} s, final mean return {summary['final_mean_return']}, "
              f"threshold at step {summary['steps_to_threshold']}")
        ok = True
        if args.min_return is not None and not summary["final_mean_return"] >= args.min_return:
            print(f"FAIL: final mean return {summary['final_mean_return']} < {args.min_return}")
            ok = False
        if (args.eval_min_return is not None or args.eval_max_return is not None
                or args.eval_min_terminated is not None):
            out = subprocess.run([args.lockstep, "eval", run, "--episodes", "100",
                                  "--deterministic", "--json"],
                                 check=True, capture_output=True, text=True).stdout
            ev = json.loads(out)
            print(f"  evaluation: return {ev['mean_return']:.2f} +- {ev['std_return']:.2f}, "
                  f"terminated {ev['terminated_share']:.2f}")
            if args.eval_min_return is not None and not ev["mean_return"] >= args.eval_min_return:
                print(f"FAIL: evaluation return {ev['mean_return']} < {args.eval_min_return}")
                ok = False
            if args.eval_max_return is not None and not ev["mean_return"] <= args.eval_max_return:
                print(f"FAIL: evaluation return {ev['mean_return']} > {args.eval_max_return}")
                ok = False
            if (args.eval_min_terminated is not None
                    and not ev["terminated_share"] >= args.eval_min_terminated):
                print(f"FAIL: terminated share {ev['terminated_share']} < "
                      f"{args.eval_min_terminated}")
                ok = False
        return 0 if ok else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
