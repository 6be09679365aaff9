#!/usr/bin/env python3
"""`lockstep export`, read back with h5py as an offline-RL user would: every
name, shape, dtype and attribute of the Minari and D4RL layouts; rewards that
sum to the logged episode returns; observations[t+1] equal to what the
environment returns after actions[t] (replayed with `lockstep envcheck` from
the recorded states); and byte-identical files from the same command twice.
Usage: test_export.py LOCKSTEP CONFIGS_DIR"""
import csv
import filecmp
import json
import shutil
import subprocess
import sys
import tempfile
import unittest

import h5py
import numpy as np

LOCKSTEP = CONFIGS = None


def lockstep(*args):
    p = subprocess.run([LOCKSTEP, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise AssertionError(f"{args}: exit {p.returncode}\n{p.stdout}{p.stderr}")
    return p.stdout


class Export(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.work = tempfile.mkdtemp(prefix="lockstep-export-")
        cls.run_dir = f"{cls.work}/cartpole"
        lockstep("train", f"{CONFIGS}/ppo/cartpole.toml", "--out", cls.run_dir, "--total-steps", 40960)
        cls.minari = json.loads(lockstep("export", cls.run_dir, "--format", "minari", "--episodes", 40,
                                         "--instances", 16, "--out", f"{cls.work}/minari",
                                         "--dataset-id", "lockstep/cartpole/ppo-v0", "--json"))
        cls.d4rl = json.loads(lockstep("export", cls.run_dir, "--format", "d4rl", "--episodes", 40,
                                       "--instances", 16, "--out", f"{cls.work}/cartpole_d4rl.hdf5",
                                       "--json"))
        cls.data = f"{cls.work}/minari/lockstep/cartpole/ppo-v0/data"

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.work, ignore_errors=True)

    def test_minari_layout(self):
        with open(f"{self.data}/metadata.json") as f:
            meta = json.load(f)
        for key in ("dataset_id", "minari_version", "total_episodes", "total_steps", "data_format",
                    "observation_space", "action_space", "env_spec", "algorithm_name", "author"):
            self.assertIn(key, meta)
        self.assertEqual(meta["dataset_id"], "lockstep/cartpole/ppo-v0")
        self.assertTrue(meta["minari_version"].startswith("0.5"))
        self.assertEqual(meta["data_format"], "hdf5")
        self.assertEqual(meta["total_episodes"], 40)
        obs_space = json.loads(meta["observation_space"])  # serialised as Minari does: a JSON string
        self.assertEqual(obs_space["type"], "Box")
        self.assertEqual(obs_space["dtype"], "float32")
        self.assertEqual(obs_space["shape"], [4])
        self.assertAlmostEqual(obs_space["high"][0], 4.8, places=5)
        self.assertEqual(json.loads(meta["action_space"]),
                         {"type": "Discrete", "dtype": "int64", "start": 0, "n": 2})
        spec = json.loads(meta["env_spec"])
        self.assertEqual(spec["id"], "CartPole-v1")
        self.assertEqual(spec["entry_point"], "gymnasium.envs.classic_control.cartpole:CartPoleEnv")
        self.assertEqual(spec["max_episode_steps"], 500)
        total = 0
        with h5py.File(f"{self.data}/main_data.hdf5", "r") as f:
            self.assertEqual(sorted(f.keys()), sorted(f"episode_{i}" for i in range(40)))
            for i in range(40):
                g = f[f"episode_{i}"]
                t = int(g.attrs["total_steps"])
                self.assertEqual(int(g.attrs["id"]), i)
                self.assertIn("seed", g.attrs)
                self.assertEqual(g["observations"].shape, (t + 1, 4))
                self.assertEqual(g["observations"].dtype, np.float32)
                self.assertEqual(g["actions"].shape, (t,))
                self.assertEqual(g["actions"].dtype, np.int64)
                self.assertEqual(g["rewards"].shape, (t,))
                self.assertEqual(g["rewards"].dtype, np.float64)
                for key in ("terminations", "truncations"):
                    self.assertEqual(g[key].shape, (t,))
                    self.assertEqual(g[key].dtype, np.bool_)
                for key in ("observations", "actions", "rewards", "terminations", "truncations"):
                    self.assertIsNotNone(g[key].chunks, key)
                    self.assertIsNone(g[key].maxshape[0], key)  # extendible
                # Exactly the last step ends the episode.
                ends = g["terminations"][:] | g["truncations"][:]
                self.assertTrue(ends[-1])
                self.assertFalse(ends[:-1].any())
                # Rewards sum to the environment's own logged return.
                self.assertEqual(g["rewards"][:].sum(), self.minari["returns"][i])
                total += t
        self.assertEqual(meta["total_steps"], total)

    def test_minari_observations_replay_through_the_environment(self):
        names = ["x", "x_dot", "theta", "theta_dot"]
        path = f"{self.work}/replay.csv"
        rows = 0
        with h5py.File(f"{self.data}/main_data.hdf5", "r") as f, open(path, "w", newline="") as out:
            w = csv.writer(out)
            w.writerow(["episode", "t", "state_dtype", *names, "action", "reward", "terminated",
                        "truncated", *[f"next_{n}" for n in names], *[f"obs_{n}" for n in names]])
            for i in range(40):
                g = f[f"episode_{i}"]
                state = {n: g["infos"][n][:] for n in names}
                obs, actions, rewards = g["observations"][:], g["actions"][:], g["rewards"][:]
                # The state after the last step is not recorded (the instance reset).
                for t in range(len(actions) - 1):
                    w.writerow([i, t, "float64", *[repr(float(state[n][t])) for n in names],
                                int(actions[t]), repr(float(rewards[t])),
                                int(g["terminations"][t]), int(g["truncations"][t]),
                                *[repr(float(state[n][t + 1])) for n in names],
                                *[repr(float(v)) for v in obs[t + 1]]])
                    rows += 1
        out = lockstep("envcheck", "CartPole-v1", path)
        self.assertIn(f"{rows} rows, 0 mismatching rows", out)
        # The recorded state before step t is the observation at t (float32).
        with h5py.File(f"{self.data}/main_data.hdf5", "r") as f:
            g = f["episode_3"]
            np.testing.assert_array_equal(
                np.stack([g["infos"][n][:] for n in names], 1).astype(np.float32),
                g["observations"][:-1])

    def test_minatar_observations_keep_their_bytes_and_states_their_values(self):
        run_dir = f"{self.work}/breakout"
        lockstep("train", f"{CONFIGS}/ppo/minatar_breakout.toml", "--out", run_dir,
                 "--total-steps", 4096, "--set", "num_envs=16", "--set", "ppo.rollout_steps=32")
        lockstep("export", run_dir, "--format", "minari", "--episodes", 8, "--instances", 4,
                 "--out", f"{self.work}/breakout_minari", "--dataset-id", "lockstep/breakout/ppo-v0")
        data = f"{self.work}/breakout_minari/lockstep/breakout/ppo-v0/data/main_data.hdf5"
        with h5py.File(data, "r") as f:
            for name in f:
                e = f[name]
                obs = e["observations"][:]
                self.assertEqual(obs.dtype, np.uint8)
                self.assertEqual(obs.shape[1:], (10, 10, 4))
                self.assertTrue(set(np.unique(obs)) <= {0, 1})
                self.assertTrue((obs[:, 9, :, 0].sum(axis=1) == 1).all())  # one paddle cell
                infos = e["infos"]
                # The state before each step is the game's: the paddle column is
                # where channel 0 is (observations have one more row, the final one).
                pos = infos["pos"][:]
                self.assertEqual(len(pos), len(obs) - 1)
                np.testing.assert_array_equal(pos, obs[:-1, 9, :, 0].argmax(axis=1))
                self.assertTrue(((infos["ball_x"][:] >= 0) & (infos["ball_x"][:] <= 9)).all())

    def test_d4rl_layout(self):
        with h5py.File(f"{self.work}/cartpole_d4rl.hdf5", "r") as f:
            n = f["rewards"].shape[0]
            self.assertEqual(n, self.d4rl["transitions"])
            expected = {"observations": ((n, 4), np.float32), "next_observations": ((n, 4), np.float32),
                        "actions": ((n,), np.int64), "rewards": ((n,), np.float32),
                        "terminals": ((n,), np.bool_), "timeouts": ((n,), np.bool_)}
            for key, (shape, dtype) in expected.items():
                self.assertEqual(f[key].shape, shape, key)
                self.assertEqual(f[key].dtype, dtype, key)
            for key in ("algorithm", "policy_step", "seed"):
                self.assertIn(key, f["metadata"].attrs)
            self.assertEqual(int(f["metadata"].attrs["policy_step"]), 40960)
            ends = f["terminals"][:] | f["timeouts"][:]
            self.assertEqual(int(ends.sum()), 40)
            self.assertTrue(ends[-1])
            # Per-episode reward sums equal the logged returns.
            bounds = np.flatnonzero(ends) + 1
            sums = [seg.sum() for seg in np.split(f["rewards"][:].astype(np.float64), bounds[:-1])]
            self.assertEqual(sums, self.d4rl["returns"])
            # Within an episode, next_observations[k] is observations[k + 1].
            obs, nxt = f["observations"][:], f["next_observations"][:]
            inside = ~ends[:-1]
            np.testing.assert_array_equal(nxt[:-1][inside], obs[1:][inside])

    def test_same_command_gives_byte_identical_files(self):
        lockstep("export", self.run_dir, "--format", "minari", "--episodes", 40, "--instances", 16,
                 "--out", f"{self.work}/again", "--dataset-id", "lockstep/cartpole/ppo-v0")
        lockstep("export", self.run_dir, "--format", "d4rl", "--episodes", 40, "--instances", 16,
                 "--out", f"{self.work}/again_d4rl.hdf5")
        again = f"{self.work}/again/lockstep/cartpole/ppo-v0/data"
        for name in ("main_data.hdf5", "metadata.json"):
            self.assertTrue(filecmp.cmp(f"{self.data}/{name}", f"{again}/{name}", shallow=False), name)
        self.assertTrue(filecmp.cmp(f"{self.work}/cartpole_d4rl.hdf5", f"{self.work}/again_d4rl.hdf5",
                                    shallow=False))

    def test_random_policy_and_bad_input(self):
        out = json.loads(lockstep("export", self.run_dir, "--format", "d4rl", "--steps", 5000,
                                  "--policy", "random", "--out", f"{self.work}/random.hdf5", "--json"))
        self.assertGreaterEqual(out["transitions"], 5000)
        self.assertLess(out["mean_return"], 60)  # a random CartPole policy lasts about 22 steps
        for args, message in (
                (("--format", "parquet", "--episodes", 1), "--format must be minari or d4rl"),
                (("--format", "d4rl"), "give one of --episodes E or --steps S"),
                (("--format", "d4rl", "--episodes", 1, "--policy", "checkpoint:step_7"), "no such checkpoint"),
                (("--format", "minari", "--episodes", 1, "--dataset-id", "nover"), "must be namespace/name-vN")):
            p = subprocess.run([LOCKSTEP, "export", self.run_dir, *map(str, args)], capture_output=True, text=True)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(message, p.stderr)


if __name__ == "__main__":
    LOCKSTEP, CONFIGS = sys.argv[1], sys.argv[2]
    unittest.main(argv=sys.argv[:1], verbosity=2)
