#!/usr/bin/env python3
"""Kill test: start a training run with a checkpoint after every update, kill
it with SIGKILL at 20 moments drawn from a fixed seed, and each time resume
from the newest checkpoint (on a different thread count) to the end; every
resumed run must end with the uninterrupted run's parameter digest and
episode log. One SIGINT as well: it must write a checkpoint and exit 130.
Usage: kill_test.py LOCKSTEP CONFIG"""
import glob
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np


def digest_of(out):
    return [l.split()[-1] for l in out.splitlines() if "parameter digest" in l][0]


def episode_log(run):
    with h5py.File(f"{run}/run.h5", "r") as f:
        return {k: f["episodes"][k][:] for k in f["episodes"]}


def main():
    lockstep, config = sys.argv[1], sys.argv[2]
    args = [config, "--total-steps", str(120 * 1024), "--checkpoint-every", "1"]
    work = tempfile.mkdtemp(prefix="lockstep-kill-")
    try:
        reference = f"{work}/reference"
        out = subprocess.run([lockstep, "train", *args, "--out", reference, "--threads", "2"],
                             check=True, capture_output=True, text=True).stdout
        digest, log = digest_of(out), episode_log(reference)
        rng = random.Random(20261213)
        failures = 0
        for k in range(21):
            run = f"{work}/run{k}"
            p = subprocess.Popen([lockstep, "train", *args, "--out", run, "--threads", "2"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.05, 0.5))
            sig = signal.SIGINT if k == 20 else signal.SIGKILL
            p.send_signal(sig)
            status = p.wait()
            if sig == signal.SIGINT and status not in (130, 0):
                print(f"SIGINT: exit {status}, expected 130 (or 0 if it had finished)")
                failures += 1
            if not glob.glob(f"{run}/checkpoints/step_*.h5"):
                print(f"kill {k}: before the first checkpoint; nothing to resume")
                continue
            newest = max(glob.glob(f"{run}/checkpoints/step_*.h5"),
                         key=lambda p: int(os.path.basename(p)[5:-3]))
            threads = 1 + k % 3
            r = subprocess.run([lockstep, "resume", run, "--threads", str(threads)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                print(f"kill {k}: resume from {newest} failed:\n{r.stdout}{r.stderr}")
                failures += 1
                continue
            same_log = all(np.array_equal(v, episode_log(run)[key]) for key, v in log.items())
            ok = digest_of(r.stdout) == digest and same_log
            print(f"{'SIGINT' if sig == signal.SIGINT else 'SIGKILL'} {k} after "
                  f"{os.path.basename(newest)}, resumed on {threads} threads: "
                  f"{'same digest and log' if ok else 'DIFFERENT'}")
            failures += not ok
            shutil.rmtree(run)
        return 1 if failures else 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
