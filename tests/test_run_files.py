#!/usr/bin/env python3
"""Run folders through the command line: resume from checkpoints (any thread
count) reproduces the uninterrupted run; verify reproduces a run and names the
first divergent update after a checkpoint is tampered with; corrupt or foreign
files and unwritable folders are clean errors (exit 2) that leave the previous
checkpoint untouched. Usage: test_run_files.py LOCKSTEP CONFIGS_DIR"""
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

import h5py
import numpy as np
import xxhash

from sealed import reseal

LOCKSTEP = CONFIGS = None


def run(*args, expect=0):
    p = subprocess.run([LOCKSTEP, *map(str, args)], capture_output=True, text=True)
    if p.returncode != expect:
        raise AssertionError(f"{args}: exit {p.returncode}, expected {expect}\n{p.stdout}{p.stderr}")
    return p.stdout + p.stderr


def digest_of(out):
    return [l.split()[-1] for l in out.splitlines() if "parameter digest" in l][0]


def logs(run_dir):
    with h5py.File(f"{run_dir}/run.h5", "r") as f:
        episodes = {k: f["episodes"][k][:] for k in f["episodes"]}
        digests = {k: f["digests"][k][:] for k in f["digests"]}
    return episodes, digests


def read_bytes(path):
    with open(path, "rb") as f:
        return f.read()


def checkpoints(run_dir):
    files = glob.glob(f"{run_dir}/checkpoints/step_*.h5")
    return sorted(files, key=lambda p: int(os.path.basename(p)[5:-3]))


class RunFiles(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.work = tempfile.mkdtemp(prefix="lockstep-runfiles-")
        # PPO (discrete) and A2C (continuous, normalised observations, the
        # parameter average): 30 updates each.
        cls.cases = {
            "ppo": (f"{CONFIGS}/ppo/cartpole.toml", ["--total-steps", 30 * 1024]),
            "a2c": (f"{CONFIGS}/a2c/cartpole.toml",
                    ["--total-steps", 30 * 128, "--set", "env_id=Pendulum-v1",
                     "--set", "env.normalize_obs=true", "--set", "a2c.eval_average_tau=0.05"]),
            # MinAtar: uint8 grids, sticky actions drawn inside steps, a conv
            # trunk (PPO) and a conv Q net over a bit-packed, prioritised,
            # 3-step replay that wraps (DQN).
            "ppo_minatar": (f"{CONFIGS}/ppo/minatar_breakout.toml",
                            ["--total-steps", 30 * 16 * 32, "--set", "num_envs=16",
                             "--set", "ppo.rollout_steps=32", "--set", "ppo.minibatches=4",
                             "--set", "net.conv_filters=[8]", "--set", "net.conv_kernels=[3]",
                             "--set", "net.conv_strides=[1]", "--set", "net.trunk=[32]",
                             "--set", "net.actor_hidden=[]", "--set", "net.critic_hidden=[]"]),
            "dqn_minatar": (f"{CONFIGS}/dqn/minatar_breakout.toml",
                            ["--total-steps", 30 * 200, "--set", "num_envs=4",
                             "--set", "dqn.iteration_steps=200", "--set", "dqn.buffer_size=2000",
                             "--set", "dqn.learning_starts=1000", "--set", "dqn.train_every=8",
                             "--set", "dqn.target_every=400", "--set", "dqn.prioritized=true",
                             "--set", "dqn.n_step=3", "--set", "dqn.double_q=true",
                             "--set", "net.dueling=true", "--set", "dqn.keep_end_obs=true"]),
            # LunarLander: Box2D worlds rebuilt from their action logs on resume,
            # checkpoints taken mid-episode (discrete and continuous actions).
            "ppo_lunar": (f"{CONFIGS}/ppo/lunarlander.toml",
                          ["--total-steps", 30 * 16 * 64, "--set", "ppo.rollout_steps=64",
                           "--set", "ppo.minibatches=4", "--set", "ppo.epochs=2"]),
            "ppo_lunar_continuous": (f"{CONFIGS}/ppo/lunarlander_continuous.toml",
                                     ["--total-steps", 30 * 16 * 64, "--set", "ppo.rollout_steps=64",
                                      "--set", "ppo.minibatches=4", "--set", "ppo.epochs=2"]),
            # The book's A2C with its LunarLander shaping, which ends episodes the
            # env would continue (the wrapper's end_episodes).
            "a2c_book_lunar": (f"{CONFIGS}/book/a2c_lunarlander.toml",
                               ["--total-steps", 30 * 16 * 25]),
            # DDPG: actor, critic, their targets and optimisers, OU noise per instance,
            # a replay that wraps.
            "ddpg": (f"{CONFIGS}/ddpg/pendulum.toml",
                     ["--total-steps", 30 * 200, "--set", "num_envs=2",
                      "--set", "ddpg.learning_starts=1000", "--set", "ddpg.buffer_size=2000",
                      "--set", "ddpg.iteration_steps=200", "--set", "ddpg.noise=\"ou\"",
                      "--set", "net.actor_hidden=[32, 32]", "--set", "net.critic_hidden=[32, 32]",
                      "--set", "shard_size=16"]),
            "td3": (f"{CONFIGS}/td3/pendulum.toml",
                    ["--total-steps", 30 * 200, "--set", "num_envs=2",
                     "--set", "td3.learning_starts=1000", "--set", "td3.buffer_size=2000",
                     "--set", "td3.iteration_steps=200", "--set", "td3.eval_average_tau=0.05",
                     "--set", "net.actor_hidden=[32, 32]", "--set", "net.critic_hidden=[32, 32]",
                     "--set", "shard_size=16"]),
            # The book's DDPG on Racing-v0: its episode-length schedule (the
            # wrapper's episode counts) and its scripted full-throttle episodes.
            "ddpg_book_racing": (f"{CONFIGS}/book/ddpg_racing.toml",
                                 ["--total-steps", 30 * 100, "--set", "ddpg.learning_starts=300",
                                  "--set", "ddpg.buffer_size=2000", "--set", "ddpg.batch_size=32",
                                  "--set", "ddpg.iteration_steps=100",
                                  "--set", "net.actor_hidden=[32, 32]",
                                  "--set", "net.critic_hidden=[32, 32]", "--set", "shard_size=16"]),
            # SAC: actor, twin critics and their targets, the log temperature and
            # the three optimisers, a replay that wraps.
            "sac": (f"{CONFIGS}/sac/pendulum.toml",
                    ["--total-steps", 30 * 200, "--set", "num_envs=2",
                     "--set", "sac.learning_starts=1000", "--set", "sac.buffer_size=2000",
                     "--set", "sac.iteration_steps=200", "--set", "sac.keep_end_obs=true",
                     "--set", "sac.eval_average_tau=0.05",
                     "--set", "net.actor_hidden=[32, 32]", "--set", "net.critic_hidden=[32, 32]",
                     "--set", "shard_size=16"]),
            # TRPO: the critic's Adam alone, the policy moved by its line search;
            # continuous with normalisers, a short last value-fit minibatch.
            "trpo": (f"{CONFIGS}/trpo/pendulum.toml",
                     ["--total-steps", 30 * 2 * 128, "--set", "trpo.rollout_steps=128",
                      "--set", "trpo.critic_minibatch=100", "--set", "trpo.critic_epochs=2",
                      "--set", "env.normalize_obs=true", "--set", "env.normalize_reward=true"]),
            # A3C: the ring of parameter versions a stale schedule reads (S = W - 1)
            # with the observation statistics versioned beside them, the global
            # Adam, every worker's environments.
            "a3c": (f"{CONFIGS}/book/a3c_cartpole.toml",
                    ["--total-steps", 30 * 4 * 25, "--set", "net.trunk=[32, 16]",
                     "--set", "env.normalize_obs=true", "--set", "a3c.eval_average_tau=0.05"]),
            # Racing: the chassis's floats put back into rebuilt worlds on resume.
            "ppo_racing": (f"{CONFIGS}/ppo/racing.toml",
                           ["--total-steps", 30 * 16 * 64, "--set", "ppo.rollout_steps=64",
                            "--set", "ppo.minibatches=4", "--set", "ppo.epochs=2"]),
        }
        cls.reference = {}
        for name, (config, extra) in cls.cases.items():
            out_dir = f"{cls.work}/{name}"
            out = run("train", config, "--out", out_dir, "--threads", 2, "--checkpoint-every", 5,
                      *extra)
            cls.reference[name] = (digest_of(out), logs(out_dir))

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.work, ignore_errors=True)

    def assert_same_logs(self, a, b):
        for part in (0, 1):
            self.assertEqual(sorted(a[part]), sorted(b[part]))
            for key in a[part]:
                np.testing.assert_array_equal(a[part][key], b[part][key], err_msg=key)

    def test_resume_from_three_checkpoints_with_other_threads(self):
        for name in self.cases:
            digest, reference_logs = self.reference[name]
            files = checkpoints(f"{self.work}/{name}")
            self.assertGreaterEqual(len(files), 6)
            for k, (checkpoint, threads) in enumerate(zip([files[0], files[2], files[4]], [1, 4, 3])):
                copy = f"{self.work}/{name}_resume{k}"
                shutil.copytree(f"{self.work}/{name}", copy)
                for later in checkpoints(copy):  # only the chosen checkpoint and earlier remain
                    if int(os.path.basename(later)[5:-3]) > int(os.path.basename(checkpoint)[5:-3]):
                        os.remove(later)
                out = run("resume", copy, "--threads", threads)
                self.assertEqual(digest_of(out), digest, f"{name} from {checkpoint}")
                self.assert_same_logs(logs(copy), reference_logs)

    def test_heuristic_policy_flies_lunar_lander_only(self):
        # Gymnasium's heuristic lands (its mean over 1000 episodes: 243); an
        # untrained policy of 30 short updates does not.
        out = run("eval", f"{self.work}/ppo_lunar", "--policy", "heuristic", "--episodes", 50,
                  "--json")
        self.assertGreater(json.loads(out)["mean_return"], 150)
        out = run("eval", f"{self.work}/ppo_lunar", "--episodes", 50, "--json")
        self.assertLess(json.loads(out)["mean_return"], 100)
        out = run("export", f"{self.work}/ppo_lunar_continuous", "--policy", "heuristic",
                  "--episodes", 5, "--format", "d4rl", "--out", f"{self.work}/heuristic.hdf5")
        self.assertIn("(heuristic)", out)
        gif = f"{self.work}/lander.gif"
        out = run("render", f"{self.work}/ppo_lunar", "--out", gif, "--policy", "heuristic")
        self.assertIn("LunarLander-v3:", out)
        with open(gif, "rb") as f:
            self.assertEqual(f.read(6), b"GIF89a")
        # Racing's driver laps its tracks: ~72 reward a step for the 3000 steps.
        out = json.loads(run("eval", f"{self.work}/ppo_racing", "--policy", "heuristic",
                             "--episodes", 4, "--json"))
        self.assertGreater(out["mean_return"], 150000)
        # ... and eval counts its laps (from each episode's final state): a lap
        # is 0.8-1.3 km, and the distance must agree.
        laps, distance = out["laps"], out["distance_raced"]
        self.assertGreaterEqual(laps["min"], 3)
        self.assertLess(laps["mean"] * 800, distance["mean"])
        self.assertGreater((laps["mean"] + 1) * 1330, distance["mean"])
        self.assertNotIn("laps", json.loads(run("eval", f"{self.work}/ppo", "--episodes", 2,
                                                "--json")))
        gif = f"{self.work}/racing.gif"
        out = run("render", f"{self.work}/ppo_racing", "--out", gif, "--policy", "heuristic",
                  "--max-frames", 50)
        self.assertIn("Racing-v0:", out)
        with open(gif, "rb") as f:
            self.assertEqual(f.read(6), b"GIF89a")
        out = run("eval", f"{self.work}/ppo", "--policy", "heuristic", expect=2)
        self.assertIn("CartPole-v1 has no heuristic controller", out)

    def test_render_draws_a_grid_run_and_refuses_others(self):
        gif = f"{self.work}/breakout.gif"
        out = run("render", f"{self.work}/ppo_minatar", "--out", gif, "--episodes", 2)
        self.assertIn("MinAtar/Breakout-v1:", out)
        with open(gif, "rb") as f:
            self.assertEqual(f.read(6), b"GIF89a")
        out = run("render", f"{self.work}/ppo_minatar", "--out", gif, expect=2)
        self.assertIn("exists; give --force", out)
        run("render", f"{self.work}/ppo_minatar", "--out", gif, "--force")
        notes = f"{self.work}/notes.gif"
        with open(notes, "w") as f:
            f.write("not a picture")
        out = run("render", f"{self.work}/ppo_minatar", "--out", notes, "--force", expect=2)
        self.assertIn("is not a GIF: not replaced", out)
        self.assertEqual(read_bytes(notes), b"not a picture")
        out = run("render", f"{self.work}/ppo", "--out", f"{self.work}/cartpole.gif", expect=2)
        self.assertIn("render draws grid observations", out)

    def test_resume_until_step_then_to_the_end(self):
        digest, reference_logs = self.reference["ppo"]
        copy = f"{self.work}/ppo_until"
        shutil.copytree(f"{self.work}/ppo", copy)
        run("resume", copy, "--from", "step_5120", "--until-step", 12 * 1024, "--threads", 1)
        self.assertEqual(os.path.basename(checkpoints(copy)[-1]), "step_30720.h5")  # untouched
        out = run("resume", copy, "--from", "step_12288", "--threads", 2)
        self.assertEqual(digest_of(out), digest)
        self.assert_same_logs(logs(copy), reference_logs)

    def test_keep_checkpoints_deletes_only_this_runs_older_files(self):
        # PPO: nothing but checkpoints; the newest one stays.
        config, extra = self.cases["ppo"]
        one = f"{self.work}/ppo_keep_one"
        out = run("train", config, "--out", one, "--threads", 2, "--checkpoint-every", 5,
                  "--keep-checkpoints", 1, *extra)
        self.assertEqual(digest_of(out), self.reference["ppo"][0])
        self.assertIn("removed 5 older checkpoints", out)
        self.assertEqual([os.path.basename(c) for c in checkpoints(one)], ["step_30720.h5"])
        # DQN: a ring of 2000 replay rows, 200 a update, its rows in segments
        # written with each checkpoint (there every 5 updates). Resumed from
        # step_3000 with a checkpoint every update, the newest two staying.
        config, extra = self.cases["dqn_minatar"]
        digest, reference_logs = self.reference["dqn_minatar"]
        kept = f"{self.work}/dqn_keep_two"
        shutil.copytree(f"{self.work}/dqn_minatar", kept)
        # Another run's checkpoint under this folder's names: not this run's, so it stays.
        other = checkpoints(f"{self.work}/ppo")[0]
        shutil.copy(other, f"{kept}/checkpoints/step_100.h5")
        shutil.copy(other, f"{kept}/checkpoints/replay_rows_0_200.h5")
        # A link to this run's own checkpoint kept outside, and a damaged copy of
        # one: neither is provably a file lockstep wrote there, so both stay.
        outside = f"{self.work}/dqn_keep_outside.h5"
        shutil.copy(f"{kept}/checkpoints/step_1000.h5", outside)
        os.symlink(outside, f"{kept}/checkpoints/step_200.h5")
        damaged = bytearray(read_bytes(f"{kept}/checkpoints/step_2000.h5"))
        damaged[-100] ^= 1
        with open(f"{kept}/checkpoints/step_300.h5", "wb") as f:
            f.write(damaged)
        out = run("resume", kept, "--from", "step_3000", "--threads", 1, "--checkpoint-every", 1,
                  "--keep-checkpoints", 2)
        self.assertEqual(digest_of(out), digest)
        self.assert_same_logs(logs(kept), reference_logs)
        self.assertIn("left 4 files", out)
        self.assertEqual([os.path.basename(c) for c in checkpoints(kept)],
                         ["step_100.h5", "step_200.h5", "step_300.h5", "step_5800.h5",
                          "step_6000.h5"])
        self.assertTrue(os.path.isfile(outside))
        # Segments count slots of the ring: one a vector step of 4 instances,
        # 50 an update, 500 in all. step_5800 (slot 1450) needs the last 500
        # before it, from slot 950 on: every segment ending after slot 950
        # stays, the others went.
        written = [(a, a + 250) for a in range(0, 1500, 250)]
        written += [(a, a + 50) for a in range(750, 1500, 50)]
        segments = glob.glob(f"{kept}/checkpoints/replay_rows_*.h5")
        ranges = sorted(tuple(map(int, os.path.basename(p)[12:-3].split("_"))) for p in segments)
        self.assertEqual(ranges, sorted([(0, 200)] + [r for r in written if r[1] > 950]))
        # What is left is enough: the oldest checkpoint kept loads and reproduces the run.
        run("verify", kept, "--from-checkpoint", "step_5800", "--threads", 2)
        self.assertEqual(read_bytes(outside),
                         read_bytes(f"{self.work}/dqn_minatar/checkpoints/step_1000.h5"))
        run("resume", kept, "--keep-checkpoints", 0, expect=2)

    def test_verify_reproduces_and_names_a_tampered_update(self):
        out = run("verify", f"{self.work}/ppo", "--threads", 1)
        self.assertIn("reproduced 30 updates", out)
        # A run of another ISA level (its bits differ by design) is refused in one line.
        other = f"{self.work}/ppo_other_isa"
        shutil.copytree(f"{self.work}/ppo", other)
        with h5py.File(f"{other}/run.h5", "r+") as f:
            mine = f.attrs["isa"].decode()
            del f.attrs["isa"]
            f.attrs.create("isa", np.bytes_(b"x86-64-v2" if mine != "x86-64-v2" else b"x86-64-v4"))
        reseal(f"{other}/run.h5")
        out = run("verify", other, expect=2)
        self.assertIn(f"this is an {mine} build", out)
        self.assertEqual(len(out.strip().splitlines()), 1, out)
        # Nor is it resumed: a run continued on another level matches no build's bits.
        theirs = "x86-64-v2" if mine != "x86-64-v2" else "x86-64-v4"
        before = sorted(os.listdir(f"{other}/checkpoints"))
        out = run("resume", other, expect=2)
        self.assertIn(f"resume it with an {theirs} build", out)
        self.assertEqual(len(out.strip().splitlines()), 1, out)
        self.assertEqual(sorted(os.listdir(f"{other}/checkpoints")), before)
        copy = f"{self.work}/ppo_tampered"
        shutil.copytree(f"{self.work}/ppo", copy)
        run("verify", copy, "--from-checkpoint", "step_10240")  # untampered: passes
        with h5py.File(f"{copy}/checkpoints/step_10240.h5", "r+") as f:
            params = f["state/actor_params"]
            bits = params[:].view(np.uint32)
            bits[17] ^= 1 << 3  # one bit of one byte of one stored parameter
            params[:] = bits.view(np.float32)
        reseal(f"{copy}/checkpoints/step_10240.h5")
        # The checkpoint's buffers carry their digests: the flipped one is named, not used.
        out = run("verify", copy, "--from-checkpoint", "step_10240", expect=2)
        self.assertIn("'state/actor_params' is corrupt", out)
        self.assertIn("the previous checkpoint is step_5120", out)
        # A run file whose chain differs from update 8 on (and whose digest
        # attribute was rewritten to match, as a run of another build would be):
        # the first update whose digest differs is named, with both digests.
        with h5py.File(f"{copy}/run.h5", "r+") as f:
            chain = f["digests/total"][:]
            chain[7, 0] ^= np.uint64(1)
            f["digests/total"][...] = chain
            f["digests/total"].attrs["xxh3_128"] = xxhash.xxh3_128_hexdigest(chain.tobytes())
        reseal(f"{copy}/run.h5")
        out = run("verify", copy, "--threads", 2, expect=1)
        self.assertIn("update 8 differs from the run (the whole-state digest only: re-run ", out)
        # Without the rewritten digest the tampered file is named as corrupt.
        with h5py.File(f"{copy}/run.h5", "r+") as f:
            chain[7, 0] ^= np.uint64(2)
            f["digests/total"][...] = chain
        reseal(f"{copy}/run.h5")
        out = run("verify", copy, expect=2)
        self.assertIn("'digests/total' is corrupt", out)

    def test_corrupt_and_foreign_files_are_clean_errors(self):
        copy = f"{self.work}/ppo_corrupt"
        shutil.copytree(f"{self.work}/ppo", copy)
        newest = checkpoints(copy)[-1]
        before = read_bytes(checkpoints(copy)[0])
        for path in (f"{copy}/run.h5", newest):
            with open(path, "r+b") as f:
                f.seek(512)
                f.write(b"\0" * 8)  # the HDF5 signature, after lockstep's seal
        reseal(f"{copy}/run.h5")  # past the seal: libhdf5 finds no signature
        self.assertIn("run.h5: not an HDF5 file", run("inspect", f"{copy}/run.h5", expect=2))
        self.assertIn(": corrupt (its bytes do not match the digest in its header)",
                      run("inspect", newest, expect=2))
        for args in (("verify", copy), ("resume", copy), ("eval", copy), ("inspect", newest),
                     ("inspect", f"{copy}/run.h5"), ("verify", copy, "--from-checkpoint", "step_1024")):
            out = run(*args, expect=2)
            self.assertEqual(out.count("error"), 1, out)
            self.assertTrue("not an HDF5 file" in out or "corrupt" in out, out)
        self.assertEqual(read_bytes(checkpoints(copy)[0]), before)
        # A checkpoint of another config (other network shapes).
        other = f"{self.work}/other"
        run("train", f"{CONFIGS}/ppo/cartpole.toml", "--out", other, "--total-steps", 2048,
            "--set", "net.actor_hidden=[32]")
        shutil.copy(checkpoints(other)[-1], f"{self.work}/ppo/checkpoints/step_99.h5")
        try:
            out = run("verify", f"{self.work}/ppo", "--from-checkpoint", "step_99", expect=2)
            self.assertIn("a checkpoint of another run", out)
            out = run("resume", f"{self.work}/ppo", "--from", "step_99", expect=2)
            self.assertIn("a checkpoint of another run", out)
        finally:
            os.remove(f"{self.work}/ppo/checkpoints/step_99.h5")
        run("resume", f"{self.work}/no_such_run", expect=2)
        run("verify", f"{self.work}/no_such_run", expect=2)

    def test_unwritable_or_full_output_keeps_the_previous_checkpoint(self):
        copy = f"{self.work}/ppo_unwritable"
        shutil.copytree(f"{self.work}/ppo", copy)
        files = checkpoints(copy)
        keep = files[1]
        for later in files[2:]:
            os.remove(later)
        before = read_bytes(keep)
        # The checkpoints folder replaced by a file: nothing can be created in it.
        shutil.move(f"{copy}/checkpoints", f"{copy}/saved")
        open(f"{copy}/checkpoints", "w").close()
        out = run("resume", copy, "--from", f"{copy}/saved/{os.path.basename(keep)}", expect=2)
        self.assertEqual(out.count("error"), 1, out)
        self.assertEqual(read_bytes(f"{copy}/saved/{os.path.basename(keep)}"), before)
        # A full disk: a file-size limit makes every write beyond it fail.
        os.remove(f"{copy}/checkpoints")
        shutil.move(f"{copy}/saved", f"{copy}/checkpoints")
        p = subprocess.run(["bash", "-c", f"trap '' XFSZ; ulimit -f 64; exec {LOCKSTEP} resume {copy}"],
                           capture_output=True, text=True)
        self.assertEqual(p.returncode, 2, p.stdout + p.stderr)
        self.assertIn("disk full", p.stderr)
        self.assertEqual(read_bytes(keep), before)


if __name__ == "__main__":
    LOCKSTEP, CONFIGS = sys.argv[1], sys.argv[2]
    unittest.main(argv=sys.argv[:1], verbosity=2)
