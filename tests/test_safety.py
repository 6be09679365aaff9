#!/usr/bin/env python3
"""Nothing a user types may destroy data: protected paths, what --force and
export may replace, run-folder locks, checkpoints and logs that carry their
own digests, and the run's identity. Every test works in a temporary folder
it makes (the current folder and $HOME of each command are inside it too);
none touches a system path. Usage: test_safety.py LOCKSTEP CONFIGS_DIR DATA_DIR"""
import glob
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

import h5py
import numpy as np

from sealed import reseal

LOCKSTEP = CONFIGS = DATA = None
WORK = None


def env():
    e = dict(os.environ)
    e["HOME"] = f"{WORK}/home"
    return e


def popen(*args):
    return subprocess.Popen([LOCKSTEP, *map(str, args)], stdout=subprocess.PIPE, text=True,
                            cwd=WORK, env=env())


def run(*args, expect=0, cwd=None):
    p = subprocess.run([LOCKSTEP, *map(str, args)], capture_output=True, text=True,
                       cwd=cwd or WORK, env=env())
    out = p.stdout + p.stderr
    if p.returncode != expect:
        raise AssertionError(f"{args}: exit {p.returncode}, expected {expect}\n{out}")
    if expect == 2:
        assert out.count("error") == 1, f"{args}: expected one error line\n{out}"
    return out


def digest_of(out):
    return [l.split()[-1] for l in out.splitlines() if "parameter digest" in l][0]


def tree(path):
    """Every file below path with its bytes: what must survive a refused command."""
    files = {}
    for root, _, names in os.walk(path):
        for n in names:
            if n == "lockstep.lock":  # the lock's own bookkeeping (the holder's pid)
                continue
            p = os.path.join(root, n)
            with open(p, "rb") as f:
                files[os.path.relpath(p, path)] = f.read()
    return files


def attr(f, name):
    value = f.attrs[name]
    return value.decode() if isinstance(value, bytes) else value


def checkpoints(run_dir):
    files = glob.glob(f"{run_dir}/checkpoints/step_*.h5")
    return sorted(files, key=lambda p: int(os.path.basename(p)[5:-3]))


def flip(path, dataset, index=3):
    """One bit of one element, written back through h5py (attributes kept) and
    resealed: the dataset's own digest must catch it (behind the seal)."""
    with h5py.File(path, "r+") as f:
        data = f[dataset][:]
        raw = data.view(np.uint8).reshape(-1)
        raw[index] ^= 1 << 2
        f[dataset][...] = raw.view(data.dtype).reshape(data.shape)
    reseal(path)


def flip_on_disk(path, dataset, index=3):
    """One bit of one element flipped in the file's bytes, as a disk would."""
    with h5py.File(path, "r") as f:
        d = f[dataset]
        offset = d.id.get_offset() if d.chunks is None else d.id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as f:
        f.seek(offset + index)
        byte = f.read(1)[0]
        f.seek(offset + index)
        f.write(bytes([byte ^ (1 << 2)]))


PPO = None
SHORT = ["--total-steps", 8 * 1024, "--checkpoint-every", 2, "--threads", 2]


class Safety(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        global PPO
        PPO = f"{CONFIGS}/ppo/cartpole.toml"
        os.makedirs(f"{WORK}/home", exist_ok=True)
        cls.reference = f"{WORK}/reference"
        cls.digest = digest_of(run("train", PPO, "--out", cls.reference, *SHORT))

    def fresh_run(self, name):
        path = f"{WORK}/{name}"
        shutil.rmtree(path, ignore_errors=True)
        shutil.copytree(self.reference, path)
        return path

    # --- 1. It deletes only what it wrote ---------------------------------------------------

    def test_protected_paths_are_refused_before_anything_is_read(self):
        deep = f"{WORK}/a/b"
        os.makedirs(deep, exist_ok=True)
        for folder in (deep, f"{WORK}/a", f"{WORK}/home"):
            open(f"{folder}/keep.txt", "w").write("mine")
        link = f"{deep}/link_to_parent"
        if not os.path.islink(link):
            os.symlink(f"{WORK}/a", link)
        before = tree(f"{WORK}/a"), tree(f"{WORK}/home")
        for out in (".", "..", f"{WORK}/a", "link_to_parent", f"{WORK}/home", f"{WORK}/home/",
                    ""):
            # The config does not exist: the output is refused before it is read.
            msg = run("train", f"{WORK}/no_such.toml", "--out", out, "--force", expect=2, cwd=deep)
            self.assertNotIn("no_such.toml", msg)
            run("export", self.reference, "--format", "d4rl", "--episodes", 1, "--out", out,
                expect=2, cwd=deep)
        run("train", PPO, "--total-steps", 1024, "--json-summary", ".", expect=2, cwd=deep)
        self.assertEqual((tree(f"{WORK}/a"), tree(f"{WORK}/home")), before)

    def test_force_replaces_only_a_lockstep_run(self):
        user = f"{WORK}/user_folder"
        os.makedirs(user, exist_ok=True)
        open(f"{user}/thesis.tex", "w").write("years of work")
        plain = f"{WORK}/plain_file"
        open(plain, "w").write("data")
        mixed = self.fresh_run("mixed")
        open(f"{mixed}/notes.txt", "w").write("my notes")
        os.makedirs(f"{mixed}/checkpoints/mine", exist_ok=True)
        for out in (user, plain, mixed):
            before = tree(out) if os.path.isdir(out) else open(out).read()
            for config in (PPO, f"{CONFIGS}/book/qlearning_cliff.toml"):
                msg = run("train", config, "--out", out, "--force", "--set",
                          "tabular.episodes=10" if "cliff" in config else "ppo.rollout_steps=128",
                          expect=2)
                self.assertIn("lockstep", msg)
                after = tree(out) if os.path.isdir(out) else open(out).read()
                self.assertEqual(after, before, out)
        # Without --force an existing folder is never replaced (tabular did: exit 0).
        run("train", f"{CONFIGS}/book/qlearning_cliff.toml", "--set", "tabular.episodes=10",
            "--out", user, expect=2)
        self.assertEqual(open(f"{user}/thesis.tex").read(), "years of work")
        # A lockstep run is replaced with --force, by a run of any algorithm.
        target = self.fresh_run("replaced")
        run("train", f"{CONFIGS}/book/qlearning_cliff.toml", "--set", "tabular.episodes=10",
            "--out", target, "--force")
        with h5py.File(f"{target}/run.h5") as f:
            self.assertEqual(attr(f, "algo"), "tabular")
        self.assertTrue(checkpoints(target))
        out = run("train", PPO, "--out", target, "--force", *SHORT)
        self.assertEqual(digest_of(out), self.digest)
        self.assertEqual(glob.glob(f"{WORK}/replaced.tmp-*"), [])

    def test_a_failed_force_run_leaves_the_old_run_intact(self):
        old = self.fresh_run("kept")
        before = tree(old)
        p = popen("train", PPO, "--out", old, "--force", "--total-steps", 2_000_000, "--threads", 2)
        p.stdout.readline()  # "training ...": the new run is being written beside the old one
        time.sleep(0.3)
        p.kill()
        p.wait()
        self.assertEqual(tree(old), before)
        self.assertIn("reproduced 8 updates", run("verify", old))
        for leftover in glob.glob(f"{WORK}/kept.tmp-*"):
            shutil.rmtree(leftover)

    def test_a_force_run_keeps_the_old_folder_if_it_gains_a_foreign_file(self):
        old = self.fresh_run("gained")
        p = popen("train", PPO, "--out", old, "--force", "--total-steps", 2_000_000, "--threads", 2)
        p.stdout.readline()
        open(f"{old}/notes.txt", "w").write("written during the run")
        time.sleep(0.3)
        p.send_signal(signal.SIGINT)  # ends the run: it then tries to take the old one's place
        out = p.stdout.read()
        self.assertEqual(p.wait(), 2, out)
        self.assertEqual(open(f"{old}/notes.txt").read(), "written during the run")
        self.assertIn("reproduced 8 updates", run("verify", old))
        kept = glob.glob(f"{WORK}/gained.tmp-*")
        self.assertEqual(len(kept), 1)  # the new run, where the error line said
        self.assertTrue(os.path.exists(f"{kept[0]}/run.h5"))
        shutil.rmtree(kept[0])

    def test_export_never_overwrites_its_inputs_or_leaves_its_root(self):
        r = self.fresh_run("export_src")
        before = tree(r)
        newest = checkpoints(r)[-1]
        for out in (f"{r}/run.h5", newest, f"{r}/config.toml", r, f"{r}/checkpoints/step_99.h5"):
            run("export", r, "--format", "d4rl", "--episodes", 2, "--out", out, expect=2)
        run("train", PPO, "--total-steps", 1024, "--out", f"{WORK}/x", "--force",
            "--json-summary", f"{r}/run.h5", expect=2)
        run("resume", r, "--json-summary", newest, expect=2)
        for bad_id in ("../../escape-v0", "../escape-v0", f"{WORK}/abs/x-v0", "ns/x-v0\n",
                       "ns/na\nme-v0", "ns/x", "./x-v0", "ns/../x-v0", "ns/x-v-1", "x-v0"):
            run("export", r, "--format", "minari", "--episodes", 2, "--dataset-id", bad_id,
                expect=2)
        self.assertEqual(tree(r), before)
        self.assertFalse(os.path.exists(f"{WORK}/escape-v0"))
        self.assertFalse(os.path.exists(f"{WORK}/abs"))
        # Its own datasets it replaces with --force (never without): a D4RL file
        # and a Minari dataset, twice each.
        for _ in range(2):
            run("export", r, "--format", "d4rl", "--episodes", 2, "--out", f"{WORK}/d4rl.hdf5",
                "--force")
            run("export", r, "--format", "minari", "--episodes", 2, "--out", f"{WORK}/minari",
                "--dataset-id", "ns/name-v1", "--force")
        run("export", r, "--format", "d4rl", "--episodes", 2, "--out", f"{WORK}/d4rl.hdf5", expect=2)
        run("export", r, "--format", "minari", "--episodes", 2, "--out", f"{WORK}/minari",
            "--dataset-id", "ns/name-v1", expect=2)
        self.assertEqual(sorted(os.listdir(f"{WORK}/minari/ns")), ["name-v1"])
        self.assertEqual(sorted(os.listdir(f"{WORK}/minari/ns/name-v1/data")),
                         ["main_data.hdf5", "metadata.json"])
        json.load(open(f"{WORK}/minari/ns/name-v1/data/metadata.json"))
        # ... but not a dataset folder holding someone else's file.
        open(f"{WORK}/minari/ns/name-v1/data/mine.csv", "w").write("1,2")
        run("export", r, "--format", "minari", "--episodes", 2, "--out", f"{WORK}/minari",
            "--dataset-id", "ns/name-v1", "--force", expect=2)
        self.assertTrue(os.path.exists(f"{WORK}/minari/ns/name-v1/data/mine.csv"))

    # --- 2. One writer per run folder -------------------------------------------------------

    def test_a_second_writer_is_refused_while_the_first_runs(self):
        r = f"{WORK}/busy"
        shutil.rmtree(r, ignore_errors=True)
        p = popen("train", PPO, "--out", r, "--total-steps", 3_000_000, "--threads", 1)
        try:
            p.stdout.readline()
            for args in (("resume", r), ("train", PPO, "--out", r, "--force")):
                msg = run(*args, expect=2)
                self.assertIn(f"in use by process {p.pid}", msg)
        finally:
            p.kill()
            p.wait()

    def test_concurrent_writers_never_corrupt_a_checkpoint(self):
        base = f"{WORK}/stress_base"
        shutil.rmtree(base, ignore_errors=True)
        run("train", PPO, "--out", base, "--total-steps", 6 * 1024, "--checkpoint-every", 1,
            "--threads", 1)
        for trial in range(20):
            r = f"{WORK}/stress"
            shutil.rmtree(r, ignore_errors=True)
            shutil.copytree(base, r)
            for later in checkpoints(r)[1:]:
                os.remove(later)
            writers = 2 + trial % 3
            commands = [["resume", r, "--threads", "1", "--checkpoint-every", "1"]] * writers
            if trial % 2:  # one of them starts the run again over the same folder
                commands[-1] = ["train", PPO, "--out", r, "--force", "--total-steps", 6 * 1024,
                                "--checkpoint-every", 1, "--threads", 1]
            procs = [subprocess.Popen([LOCKSTEP, *map(str, c)], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, cwd=WORK, env=env())
                     for c in commands]
            results = [(p.wait(), p.stdout.read() + p.stderr.read()) for p in procs]
            codes = sorted(code for code, _ in results)
            self.assertIn(0, codes, results)
            self.assertTrue(all(c in (0, 2) for c in codes), results)
            for code, out in results:
                if code == 2:
                    self.assertIn("in use by process", out)
            for c in checkpoints(r):
                with h5py.File(c, "r") as f:
                    self.assertEqual(attr(f, "kind"), "lockstep checkpoint")
                run("verify", r, "--from-checkpoint", os.path.basename(c)[:-3])
            self.assertIn("reproduced 6 updates", run("verify", r))
            self.assertEqual([n for n in os.listdir(f"{r}/checkpoints") if ".tmp" in n], [])
            self.assertEqual(glob.glob(f"{r}.tmp-*"), [])

    # --- 3. Resume, eval, export and verify check what they read ----------------------------

    def test_a_flipped_bit_in_a_checkpoint_is_named_not_used(self):
        for dataset in ("state/actor_params", "state/adam_m_block0", "state/x", "state/counters"):
            r = self.fresh_run("flipped")
            newest = checkpoints(r)[-1]
            with h5py.File(newest, "r") as f:
                if dataset not in f:
                    names = []
                    f.visit(names.append)
                    self.fail(f"{dataset} not in the checkpoint: {names}")
            flip(newest, dataset)
            msg = run("resume", r, expect=2)
            self.assertIn(dataset, msg)
            self.assertIn("previous checkpoint is step_6144 (--from step_6144)", msg)
            if dataset == "state/actor_params":  # what eval and export read
                run("eval", r, "--episodes", 2, expect=2)
                run("export", r, "--format", "d4rl", "--episodes", 2, expect=2)
            out = run("resume", r, "--from", "step_6144")
            self.assertEqual(digest_of(out), self.digest)

    def test_a_bit_flipped_on_disk_is_refused_at_the_seal(self):
        # No HDF5 library reads a damaged file: its seal (the digest of all its
        # bytes) is checked first, naming the file and the checkpoint before it.
        r = self.fresh_run("flipped_on_disk")
        newest = checkpoints(r)[-1]
        flip_on_disk(newest, "state/actor_params")
        msg = run("resume", r, expect=2)
        self.assertIn(f"{os.path.basename(newest)}: corrupt (its bytes do not match the digest in "
                      "its header); the previous checkpoint is step_6144 (--from step_6144)", msg)
        self.assertEqual(len(msg.strip().splitlines()), 1, msg)
        run("eval", r, "--episodes", 2, expect=2)
        out = run("resume", r, "--from", "step_6144")
        self.assertEqual(digest_of(out), self.digest)
        r = self.fresh_run("run_file_flipped_on_disk")
        flip_on_disk(f"{r}/run.h5", "digests/total")
        for command in ("verify", "resume"):
            self.assertIn("run.h5: corrupt", run(command, r, expect=2))
        with open(f"{r}/run.h5", "r+b") as f:  # cut short
            f.truncate(os.path.getsize(f"{r}/run.h5") - 1)
        self.assertIn("run.h5: truncated or extended", run("verify", r, expect=2))

    def test_a_flipped_bit_in_the_run_file_fails_verify_and_resume(self):
        # The logs live in run.h5 alone (a checkpoint records their length and
        # digest): a flipped bit there is named by verify and by resume.
        for dataset in ("episodes/return", "episodes/length", "updates/lr", "digests/log"):
            r = self.fresh_run("flipped_run")
            flip(f"{r}/run.h5", dataset)
            for command in ("verify", "resume"):
                msg = run(command, r, expect=2)
                self.assertIn(dataset if dataset != "digests/log" else "digest", msg)

    def test_a_run_file_whose_log_is_not_the_checkpoints_is_refused(self):
        # A consistent log (every digest rewritten) of another history: the
        # checkpoint's own log digest tells it apart.
        import xxhash
        r = self.fresh_run("other_log")
        with h5py.File(f"{r}/run.h5", "r+") as f:
            returns = f["episodes/return"][:]
            returns[0] += 1.0
            f["episodes/return"][...] = returns
            f["episodes/return"].attrs["xxh3_128"] = xxhash.xxh3_128_hexdigest(returns.tobytes())
        reseal(f"{r}/run.h5")
        msg = run("resume", r, expect=2)
        self.assertTrue("does not match" in msg, msg)

    def test_a_foreign_checkpoint_is_refused(self):
        other = f"{WORK}/seed2"
        shutil.rmtree(other, ignore_errors=True)
        run("train", PPO, "--out", other, "--seed", 2, *SHORT)
        r = self.fresh_run("adopted")
        os.remove(f"{r}/config.toml")
        shutil.copy(checkpoints(other)[-1], f"{r}/checkpoints/step_99999.h5")
        for args in (("resume", r), ("eval", r), ("export", r, "--format", "d4rl", "--episodes", 1),
                     ("verify", r, "--from-checkpoint", "step_99999")):
            self.assertIn("a checkpoint of another run", run(*args, expect=2))

    def test_eval_and_export_use_the_stored_config(self):
        r = self.fresh_run("edited")
        with open(f"{r}/config.toml", "a") as f:
            f.write('\nenv_id = "Acrobot-v1"\n')
        self.assertIn("CartPole-v1", run("eval", r, "--episodes", 2))
        self.assertIn("CartPole-v1", run("export", r, "--format", "d4rl", "--episodes", 2))
        run("export", r, "--format", "d4rl", "--episodes", 2, "--policy", "random",
            "--out", f"{WORK}/random.hdf5")

    # --- 5. Files that are not what they claim ---------------------------------------------

    def test_envcheck_refuses_malformed_golden_files(self):
        golden = open(f"{DATA}/cartpole_transitions.csv").read().splitlines()[:6]
        header, rows = golden[0], golden[1:]
        col = header.split(",")

        def edit(column, value, row=0):
            out = [r.split(",") for r in rows]
            out[row][col.index(column)] = value
            return "\n".join([header] + [",".join(r) for r in out]) + "\n"

        cases = {
            "nul": ("\n".join(golden).replace("episode", "epi\0sode", 1) + "\n", "a NUL byte"),
            "cr_only": ("\r".join(golden) + "\r", "carriage return inside a line"),
            "duplicate": ("\n".join([header + ",x"] + [r + ",1" for r in rows]).replace(
                ",x", ",reward", 1) + "\n", "column 'reward' appears twice"),
            "extra": ("\n".join([header + ",note"] + [r + ",hi" for r in rows]) + "\n",
                      "unknown column 'note'"),
            "no_episode": ("\n".join(",".join(r.split(",")[1:]) for r in golden) + "\n",
                           "missing column 'episode'"),
            "dtype": (edit("state_dtype", "bogus"), "'bogus' is not float32"),
            "negative_t": (edit("t", "-1"), "'-1' is not a non-negative whole number"),
            "fractional_t": (edit("t", "0.5"), "'0.5' is not a non-negative whole number"),
            "terminated_2": (edit("terminated", "2"), "column 'terminated': '2' is not 0 or 1"),
            "nan_state": (edit("x", "nan"), "column 'x': nan is not a finite state"),
            "inf_state": (edit("theta", "inf", 2), "column 'theta': inf is not a finite state"),
            "huge_cell": (edit("x_dot", "7" * 200_000), "(200000 characters)"),
        }
        for name, (text, message) in cases.items():
            path = f"{WORK}/golden_{name}.csv"
            with open(path, "w", newline="") as f:
                f.write(text)
            out = run("envcheck", "CartPole-v1", path, expect=2)
            self.assertIn(message, out, name)
            self.assertLess(len(out), 400, name)
        with open(f"{WORK}/golden_bom.csv", "w", newline="") as f:
            f.write("\ufeff" + "\n".join(golden) + "\n")
        self.assertIn(" 0 mismatching rows", run("envcheck", "CartPole-v1", f"{WORK}/golden_bom.csv"))

    def test_a_tabular_run_resumes_verifies_and_shows_its_checkpoint(self):
        # Tabular runs are runs like any other: interrupted at a step, resumed
        # on another thread count, they end with the uninterrupted run's
        # digest; verify re-runs them; show reads the newest checkpoint.
        cliff = [f"{CONFIGS}/book/qlearning_cliff.toml", "--set", "tabular.episodes=1000",
                 "--set", "num_envs=4"]
        whole, parts = f"{WORK}/tabular_whole", f"{WORK}/tabular_parts"
        for r in (whole, parts):
            shutil.rmtree(r, ignore_errors=True)
        reference = digest_of(run("train", *cliff, "--out", whole, "--threads", 1))
        run("train", *cliff, "--out", parts, "--threads", 2, "--checkpoint-every", 7)
        middle = checkpoints(parts)[3]
        for later in checkpoints(parts)[4:]:
            os.remove(later)  # as if it had stopped there
        step = os.path.basename(middle)[:-3]
        out = run("resume", parts, "--from", step, "--threads", 1)
        self.assertIn(f"from {middle}", out)
        self.assertEqual(digest_of(out), reference)
        self.assertIn("reproduced 100 updates", run("verify", parts, "--threads", 2))
        self.assertIn("reproduced", run("verify", parts, "--from-checkpoint", step))
        values = run("show", whole, "--values").splitlines()
        self.assertEqual(values[0], "agent,state,action,value")
        self.assertEqual(len(values), 1 + 4 * 48 * 4)
        self.assertTrue(all(math.isfinite(float(v.split(",")[3])) for v in values[1:]))
        self.assertIn("13 moves", run("show", whole, "--agent", 3))
        # A changed table is refused, naming the checkpoint and its dataset.
        flip(checkpoints(whole)[-1], "state/q")
        out = run("show", whole, expect=2)
        self.assertIn("state/q", out)
        self.assertIn(os.path.basename(checkpoints(whole)[-1]), out)

    def test_a_dqn_run_resumes_bit_exact_from_a_full_prioritised_replay(self):
        # DQN through the runner: a checkpoint taken with the replay full
        # (2,000 rows, 6,000 steps) resumes on another thread count to the
        # uninterrupted run's digest; verify, eval and export work on it.
        dqn = [f"{CONFIGS}/dqn/cartpole_cleanrl.toml", "--total-steps", 6000,
               "--set", "dqn.learning_starts=1000", "--set", "dqn.buffer_size=2000",
               "--set", "dqn.prioritized=true", "--set", "dqn.n_step=3",
               "--set", "dqn.double_q=true", "--set", "net.dueling=true",
               "--set", "dqn.iteration_steps=500", "--set", "dqn.epsilon_decay_steps=3000"]
        whole, parts = f"{WORK}/dqn_whole", f"{WORK}/dqn_parts"
        for r in (whole, parts):
            shutil.rmtree(r, ignore_errors=True)
        reference = digest_of(run("train", *dqn, "--out", whole, "--threads", 2))
        run("train", *dqn, "--out", parts, "--threads", 1, "--checkpoint-every", 3)
        middle = checkpoints(parts)[2]  # iteration 9, step 4500: the replay is full
        self.assertTrue(middle.endswith("step_4500.h5"), middle)
        os.remove(checkpoints(parts)[-1])
        out = run("resume", parts, "--from", "step_4500", "--threads", 2)
        self.assertEqual(digest_of(out), reference)
        self.assertIn("reproduced 12 updates", run("verify", parts, "--threads", 1))
        ev = json.loads(run("eval", parts, "--episodes", 10, "--deterministic", "--json"))
        self.assertEqual(ev["episodes"], 10)
        out = run("export", parts, "--format", "d4rl", "--episodes", 3, "--json")
        self.assertEqual(len(json.loads(out)["returns"]), 3)

    # --- 5. Interruptions -------------------------------------------------------------------

    def test_kill_before_the_first_checkpoint_resumes_from_step_zero(self):
        # Updates of 262,144 steps: a kill right after the first line comes
        # before the first update (and so before any checkpoint) ends.
        big = ["--set", "num_envs=1024", "--set", "ppo.rollout_steps=256", "--total-steps",
               2 * 262144, "--threads", 2]
        reference = f"{WORK}/early_reference"
        shutil.rmtree(reference, ignore_errors=True)
        digest = digest_of(run("train", PPO, "--out", reference, *big))
        r = f"{WORK}/early"
        shutil.rmtree(r, ignore_errors=True)
        p = popen("train", PPO, "--out", r, *big)
        p.stdout.readline()
        p.kill()
        p.wait()
        self.assertEqual(checkpoints(r), [])
        with h5py.File(f"{r}/run.h5", "r") as f:
            self.assertEqual(attr(f, "kind"), "lockstep run")
            self.assertEqual(int(f.attrs["updates"]), 0)
        out = run("resume", r, "--threads", 1)
        self.assertIn("no checkpoint yet", out)
        self.assertEqual(digest_of(out), digest)

    def test_stale_temporaries_are_removed_by_the_next_writer(self):
        r = self.fresh_run("stale")
        dead = 4_000_000
        while os.path.exists(f"/proc/{dead}"):
            dead += 1
        stale = [f"{r}/checkpoints/step_8192.h5.tmp-{dead}-0", f"{r}/run.h5.tmp-{dead}-3"]
        for s in stale:
            open(s, "w").write("half written")
        live = f"{r}/run.h5.tmp-{os.getpid()}-0"  # a live process's: kept
        open(live, "w").write("being written")
        run("resume", r)
        self.assertFalse(any(os.path.exists(s) for s in stale))
        self.assertTrue(os.path.exists(live))
        os.remove(live)

    def test_sigterm_writes_a_checkpoint_like_sigint(self):
        r = f"{WORK}/term"
        shutil.rmtree(r, ignore_errors=True)
        p = popen("train", PPO, "--out", r, "--total-steps", 3_000_000, "--threads", 2)
        p.stdout.readline()
        time.sleep(0.5)
        p.send_signal(signal.SIGTERM)
        self.assertEqual(p.wait(), 143)
        self.assertTrue(checkpoints(r))
        self.assertIn("reproduced", run("verify", r))

    def test_summary_totals_survive_a_resume(self):
        r = f"{WORK}/totals"
        shutil.rmtree(r, ignore_errors=True)
        run("train", PPO, "--out", r, "--total-steps", 8 * 1024, "--threads", 2)
        first = json.load(open(f"{r}/summary.json"))
        msg = run("resume", r, "--until-step", 1000)
        second = json.load(open(f"{r}/summary.json"))
        with h5py.File(f"{r}/run.h5", "r") as f:
            trained = f["updates/wall_seconds"][-1]  # the first session's, up to its last update
        self.assertEqual(second["steps"], first["steps"])
        self.assertGreaterEqual(second["wall_seconds"], trained)
        self.assertGreater(trained, 0)
        self.assertLess(second["steps_per_s"], 2 * first["steps_per_s"])
        self.assertEqual(second["steps_to_threshold"], first["steps_to_threshold"])
        r2 = self.fresh_run("rounded")
        for c in checkpoints(r2)[2:]:
            os.remove(c)
        msg = run("resume", r2, "--until-step", 5000)
        self.assertIn("rounded up to the end of an update: step 5120", msg)


if __name__ == "__main__":
    LOCKSTEP, CONFIGS, DATA = map(os.path.abspath, sys.argv[1:4])
    WORK = tempfile.mkdtemp(prefix="lockstep-safety-")
    try:
        unittest.main(argv=sys.argv[:1], verbosity=2)
    finally:
        shutil.rmtree(WORK, ignore_errors=True)
