#!/usr/bin/env python3
"""`lockstep export`, read back with h5py as an offline-RL user would: every
name, shape, dtype and attribute of the Minari and D4RL layouts (Minari's
metadata keys and per-episode reward statistics, D4RL's metadata datasets and
infos); rewards that sum to the logged episode returns; observations[t+1]
equal to what the environment returns after actions[t] (replayed with
`lockstep envcheck` from the recorded states); byte-identical files from the
same command twice and on another thread count; episodes chosen without a
bias toward short ones; executed (clipped) continuous actions; no silent
overwrite; small episodes that cost about their data; memory bounded at any
size. (tests/test_minari.py checks the same files with Minari itself.)
Usage: test_export.py LOCKSTEP CONFIGS_DIR"""
import csv
import filecmp
import json
import os
import resource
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
        # Also when a command below fails (tearDownClass runs only after a setUpClass that returned).
        cls.addClassCleanup(shutil.rmtree, cls.work, True)
        cls.run_dir = f"{cls.work}/cartpole"
        lockstep("train", f"{CONFIGS}/ppo/cartpole.toml", "--out", cls.run_dir, "--total-steps", 40960)
        cls.minari = json.loads(lockstep("export", cls.run_dir, "--format", "minari", "--episodes", 40,
                                         "--instances", 16, "--out", f"{cls.work}/minari",
                                         "--dataset-id", "lockstep/cartpole/ppo-v0", "--json"))
        cls.d4rl = json.loads(lockstep("export", cls.run_dir, "--format", "d4rl", "--episodes", 40,
                                       "--instances", 16, "--out", f"{cls.work}/cartpole_d4rl.hdf5",
                                       "--json"))
        cls.data = f"{cls.work}/minari/lockstep/cartpole/ppo-v0/data"

    def test_minari_layout(self):
        with open(f"{self.data}/metadata.json") as f:
            meta = json.load(f)
        for key in ("dataset_id", "minari_version", "total_episodes", "total_steps", "data_format",
                    "observation_space", "action_space", "env_spec", "algorithm_name", "author",
                    "author_email", "code_permalink", "description", "requirements", "dataset_size"):
            self.assertIn(key, meta)
        self.assertEqual(meta["dataset_id"], "lockstep/cartpole/ppo-v0")
        self.assertEqual(meta["minari_version"], "0.5.3")
        self.assertEqual(meta["data_format"], "hdf5")
        self.assertEqual(meta["total_episodes"], 40)
        # Lists, as Minari stores its sets (a string would print as "l, o, c, k, ...").
        self.assertEqual(meta["author"], ["lockstep"])
        self.assertEqual(meta["author_email"], [])
        self.assertEqual(meta["requirements"], ["gymnasium>=1.0"])
        self.assertIn("order they start", meta["description"])
        self.assertEqual(meta["lockstep_source"], "policy")
        # Minari's get_size: the data folder's bytes in MB, rounded to 0.1.
        size = sum(os.path.getsize(f"{self.data}/{n}") for n in os.listdir(self.data)) / 1e6
        self.assertAlmostEqual(meta["dataset_size"], round(size, 1), delta=0.1001)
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
        self.assertEqual(spec["vector_entry_point"],
                         "gymnasium.envs.classic_control.cartpole:CartPoleVectorEnv")
        self.assertEqual(spec["max_episode_steps"], 500)
        total = 0
        with h5py.File(f"{self.data}/main_data.hdf5", "r") as f:
            self.assertEqual(sorted(f.keys()), sorted(f"episode_{i}" for i in range(40)))
            instance_episodes = {}
            for i in range(40):
                g = f[f"episode_{i}"]
                t = int(g.attrs["total_steps"])
                self.assertEqual(int(g.attrs["id"]), i)
                # No Gymnasium reset seed is claimed; lockstep's own reset identity is there.
                self.assertNotIn("seed", g.attrs)
                self.assertEqual(int(g.attrs["lockstep_seed"]), 1)
                instance_episodes.setdefault(int(g.attrs["lockstep_instance"]), []).append(
                    int(g.attrs["lockstep_instance_episode"]))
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
                    self.assertIsNotNone(g[key].chunks, key)  # chunked: --compression applies
                # infos: the state at every observation (T + 1, as Minari's DataCollector).
                for name in ("x", "x_dot", "theta", "theta_dot"):
                    self.assertEqual(g["infos"][name].shape, (t + 1,), name)
                # Exactly the last step ends the episode.
                ends = g["terminations"][:] | g["truncations"][:]
                self.assertTrue(ends[-1])
                self.assertFalse(ends[:-1].any())
                # Rewards sum to the environment's own logged return, and the
                # statistics are Minari's EpisodeMetadataCallback's, bit for bit.
                rewards = g["rewards"][:]
                self.assertEqual(rewards.sum(), self.minari["returns"][i])
                for stat in ("sum", "mean", "std", "max", "min"):
                    self.assertEqual(float(g.attrs[f"rewards_{stat}"]), float(getattr(rewards, stat)()),
                                     stat)
                total += t
            # Start order: the 16 instances' first episodes, then second ones.
            self.assertEqual(sorted(instance_episodes), list(range(16)))
            for episodes in instance_episodes.values():
                self.assertEqual(episodes, list(range(len(episodes))))
        self.assertEqual(meta["total_steps"], total)

    def test_reward_statistics_match_numpy_on_uneven_rewards(self):
        # Pendulum's rewards are all different: numpy's pairwise sum and the
        # attributes must agree to the bit over 200-step episodes.
        run_dir = f"{self.work}/pendulum"
        lockstep("train", f"{CONFIGS}/ppo/pendulum.toml", "--out", run_dir, "--total-steps", 4096,
                 "--set", "num_envs=4")
        lockstep("export", run_dir, "--format", "minari", "--episodes", 6, "--instances", 3,
                 "--out", f"{self.work}/pendulum_minari", "--dataset-id", "lockstep/pendulum/ppo-v0")
        data = f"{self.work}/pendulum_minari/lockstep/pendulum/ppo-v0/data/main_data.hdf5"
        with h5py.File(data, "r") as f:
            for name in f:
                g = f[name]
                rewards = g["rewards"][:]
                for stat in ("sum", "mean", "std", "max", "min"):
                    self.assertEqual(float(g.attrs[f"rewards_{stat}"]), float(getattr(rewards, stat)()),
                                     stat)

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
                # Every step, the last one too: infos has the state after it.
                for t in range(len(actions)):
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
                g["observations"][:])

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
                # The state at each observation is the game's: the paddle
                # column is where channel 0 is.
                pos = infos["pos"][:]
                self.assertEqual(len(pos), len(obs))
                np.testing.assert_array_equal(pos, obs[:, 9, :, 0].argmax(axis=1))
                self.assertTrue(((infos["ball_x"][:] >= 0) & (infos["ball_x"][:] <= 9)).all())

    def test_d4rl_layout(self):
        with h5py.File(f"{self.work}/cartpole_d4rl.hdf5", "r") as f:
            n = f["rewards"].shape[0]
            self.assertEqual(n, self.d4rl["transitions"])
            expected = {"observations": ((n, 4), np.float32), "next_observations": ((n, 4), np.float32),
                        "actions": ((n,), np.int64), "rewards": ((n,), np.float32),
                        "terminals": ((n,), np.bool_), "timeouts": ((n,), np.bool_)}
            for name in ("x", "x_dot", "theta", "theta_dot"):
                expected[f"infos/{name}"] = ((n,), np.float64)
            for key, (shape, dtype) in expected.items():
                self.assertEqual(f[key].shape, shape, key)
                self.assertEqual(f[key].dtype, dtype, key)
            # Metadata as datasets, which D4RL's get_dataset collects (it skips attributes).
            for key in ("algorithm", "policy_step", "env_id", "lockstep_seed", "source",
                        "episode_selection"):
                self.assertIsInstance(f["metadata"][key], h5py.Dataset, key)
            self.assertEqual(int(f["metadata/policy_step"][()]), 40960)
            self.assertEqual(f["metadata/env_id"][()], b"CartPole-v1")
            ends = f["terminals"][:] | f["timeouts"][:]
            self.assertEqual(int(ends.sum()), 40)
            self.assertTrue(ends[-1])
            # Per-episode reward sums equal the logged returns, and the episodes
            # are the Minari export's, in the same (start) order.
            bounds = np.flatnonzero(ends) + 1
            sums = [seg.sum() for seg in np.split(f["rewards"][:].astype(np.float64), bounds[:-1])]
            self.assertEqual(sums, self.d4rl["returns"])
            self.assertEqual(self.d4rl["returns"], self.minari["returns"])
            # Within an episode, next_observations[k] is observations[k + 1].
            obs, nxt = f["observations"][:], f["next_observations"][:]
            inside = ~ends[:-1]
            np.testing.assert_array_equal(nxt[:-1][inside], obs[1:][inside])
            # infos: the state before each step (CartPole's state is its observation).
            state = np.stack([f["infos"][k][:] for k in ("x", "x_dot", "theta", "theta_dot")], 1)
            np.testing.assert_array_equal(state.astype(np.float32), obs)

    def test_same_command_gives_byte_identical_files(self):
        # Again, and on one thread instead of all cores.
        lockstep("export", self.run_dir, "--format", "minari", "--episodes", 40, "--instances", 16,
                 "--out", f"{self.work}/again", "--dataset-id", "lockstep/cartpole/ppo-v0", "--threads", 1)
        lockstep("export", self.run_dir, "--format", "d4rl", "--episodes", 40, "--instances", 16,
                 "--out", f"{self.work}/again_d4rl.hdf5", "--threads", 1)
        again = f"{self.work}/again/lockstep/cartpole/ppo-v0/data"
        for name in ("main_data.hdf5", "metadata.json"):
            self.assertTrue(filecmp.cmp(f"{self.data}/{name}", f"{again}/{name}", shallow=False), name)
        self.assertTrue(filecmp.cmp(f"{self.work}/cartpole_d4rl.hdf5", f"{self.work}/again_d4rl.hdf5",
                                    shallow=False))

    def test_episodes_are_not_biased_toward_short_ones(self):
        # A policy whose episodes last from ~100 to 500 steps (35% reach the
        # limit). Taking the first episodes to *finish* on 64 instances would
        # favour short ones; the start-order rule must give the mean of the
        # same policy played on one instance, within the standard errors.
        run_dir = f"{self.work}/uneven"
        lockstep("train", f"{CONFIGS}/ppo/cartpole.toml", "--out", run_dir, "--total-steps", 46080)

        def returns(instances, episodes):
            out = json.loads(lockstep("export", run_dir, "--format", "d4rl", "--episodes", episodes,
                                      "--instances", instances, "--json",
                                      "--out", f"{self.work}/uneven_{instances}.hdf5"))
            r = np.array(out["returns"])
            return r.mean(), r.std(ddof=1) / np.sqrt(len(r)), r

        one_mean, one_se, one = returns(1, 200)
        self.assertGreater(one.std(), 80)  # the lengths do vary
        # Fewer episodes than instances (the first-to-finish rule gave ~227
        # here, against ~360), and several episodes an instance.
        for instances, episodes in ((64, 40), (16, 96)):
            batch_mean, batch_se, _ = returns(instances, episodes)
            self.assertLess(abs(batch_mean - one_mean), 3 * np.hypot(batch_se, one_se),
                            (instances, episodes, batch_mean, batch_se, one_mean, one_se))

    def test_continuous_actions_are_the_executed_ones(self):
        # A Gaussian PPO policy samples torques past Pendulum's [-2, 2]; the
        # dataset holds what the environment executed (clipped), as
        # Gymnasium's Pendulum clips, in both layouts.
        run_dir = f"{self.work}/pendulum_clip"
        lockstep("train", f"{CONFIGS}/ppo/pendulum.toml", "--out", run_dir, "--total-steps", 4096,
                 "--set", "num_envs=4")
        lockstep("export", run_dir, "--format", "d4rl", "--steps", 4000, "--instances", 8,
                 "--out", f"{self.work}/pendulum_clip.hdf5")
        lockstep("export", run_dir, "--format", "minari", "--steps", 4000, "--instances", 8,
                 "--out", f"{self.work}/pendulum_clip_minari", "--dataset-id", "lockstep/clip-v0")
        with h5py.File(f"{self.work}/pendulum_clip.hdf5", "r") as f:
            a = f["actions"][:]
        self.assertEqual(a.shape[1], 1)
        self.assertLessEqual(a.max(), 2.0)
        self.assertGreaterEqual(a.min(), -2.0)
        self.assertGreater(int((np.abs(a) == 2.0).sum()), 0)  # some were clipped
        with h5py.File(f"{self.work}/pendulum_clip_minari/lockstep/clip-v0/data/main_data.hdf5") as f:
            a = np.concatenate([f[g]["actions"][:] for g in f])
        self.assertLessEqual(np.abs(a).max(), 2.0)

    def test_existing_datasets_are_replaced_only_with_force(self):
        out = f"{self.work}/overwrite"

        def args(episodes, dataset="lockstep/over-v0"):
            return ("export", self.run_dir, "--format", "minari", "--episodes", episodes,
                    "--instances", 4, "--out", out, "--dataset-id", dataset)

        def read(path):
            with open(path) as f:
                return f.read()

        lockstep(*args(3))
        meta = f"{out}/lockstep/over-v0/data/metadata.json"
        before = read(meta)
        p = subprocess.run([LOCKSTEP, *map(str, args(5))], capture_output=True, text=True)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("already exists", p.stderr)
        self.assertIn("--force", p.stderr)
        self.assertEqual(read(meta), before)
        lockstep(*args(5), "--force")
        self.assertEqual(json.loads(read(meta))["total_episodes"], 5)
        # --force never replaces what lockstep did not write.
        os.makedirs(f"{out}/lockstep/theirs-v0/data")
        with open(f"{out}/lockstep/theirs-v0/data/notes.txt", "w") as f:
            f.write("mine")
        p = subprocess.run([LOCKSTEP, *map(str, args(3, "lockstep/theirs-v0")), "--force"],
                           capture_output=True, text=True)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertTrue(os.path.exists(f"{out}/lockstep/theirs-v0/data/notes.txt"))
        # D4RL files the same way.
        d4rl = f"{self.work}/over_d4rl.hdf5"
        lockstep("export", self.run_dir, "--format", "d4rl", "--episodes", 2, "--out", d4rl)
        p = subprocess.run([LOCKSTEP, "export", self.run_dir, "--format", "d4rl", "--episodes", "3",
                            "--out", d4rl], capture_output=True, text=True)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("--force", p.stderr)
        lockstep("export", self.run_dir, "--format", "d4rl", "--episodes", 3, "--out", d4rl, "--force")
        with open(f"{self.work}/not_ours.hdf5", "w") as f:
            f.write("not lockstep's")
        p = subprocess.run([LOCKSTEP, "export", self.run_dir, "--format", "d4rl", "--episodes", "3",
                            "--out", f"{self.work}/not_ours.hdf5", "--force"], capture_output=True,
                           text=True)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertEqual(read(f"{self.work}/not_ours.hdf5"), "not lockstep's")

    def test_small_episodes_cost_about_their_data(self):
        # Random CartPole: ~22-step episodes. The old layout (HDF5's oldest
        # format, a B-tree per chunked dataset) took ~24 KB an episode, 16x its data.
        for compression in ("none", "gzip"):
            out = f"{self.work}/small_{compression}"
            lockstep("export", self.run_dir, "--format", "minari", "--steps", 20000, "--policy",
                     "random", "--out", out, "--dataset-id", "lockstep/small-v0",
                     "--compression", compression)
            path = f"{out}/lockstep/small-v0/data/main_data.hdf5"
            data = 0
            with h5py.File(path, "r") as f:
                episodes = len(f)
                for g in f.values():
                    for key in ("observations", "actions", "rewards", "terminations", "truncations"):
                        data += g[key].size * g[key].dtype.itemsize
                    for v in g["infos"].values():
                        data += v.size * v.dtype.itemsize
                    if compression == "gzip":
                        self.assertEqual(g["observations"].compression, "gzip")
            per_episode = os.path.getsize(path) / episodes
            self.assertLess(per_episode, 3.5 * data / episodes, compression)
            self.assertLess(per_episode, 6000, compression)

    def test_memory_stays_bounded_at_any_size(self):
        # Streamed to disk: the peak memory of a 4M-step export is not that of
        # a 0.5M-step one plus the data (4M CartPole steps are ~300 MB of it).
        def peak(steps, fmt):
            out = f"{self.work}/big.{fmt}"
            script = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
                      "stdout=subprocess.DEVNULL); "
                      "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
            args = [LOCKSTEP, "export", self.run_dir, "--format", fmt, "--steps", str(steps),
                    "--policy", "random", "--instances", "1024", "--out", out, "--force"]
            if fmt == "minari":
                args += ["--dataset-id", "lockstep/big-v0"]
            # Under AddressSanitizer (the asan preset) freed blocks wait in a
            # quarantine that would count as the program's memory: none here.
            options = [o for o in (os.environ.get("ASAN_OPTIONS"), "quarantine_size_mb=0") if o]
            env = dict(os.environ, ASAN_OPTIONS=":".join(options))
            kb = int(subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                                    text=True, check=True, env=env).stdout)
            return kb / 1024

        small, large = peak(500_000, "d4rl"), peak(4_000_000, "d4rl")
        self.assertLess(large, 256, (small, large))
        self.assertLess(large - small, 48, (small, large))
        self.assertLess(peak(300_000, "minari"), 256)

    def test_replay_source_writes_the_stored_training_episodes(self):
        # A DQN run's replay (2 instances, 1,500 slots that wrap) as episodes:
        # each instance's newest complete episodes, in the order they started,
        # the same lengths and returns as the run's own episode log.
        run_dir = f"{self.work}/dqn_replay"
        lockstep("train", f"{CONFIGS}/dqn/cartpole.toml", "--out", run_dir, "--total-steps", 12000,
                 "--set", "num_envs=2", "--set", "dqn.buffer_size=3000",
                 "--set", "dqn.learning_starts=1000", "--set", "dqn.keep_end_obs=true")
        out = json.loads(lockstep("export", run_dir, "--source", "replay", "--format", "minari",
                                  "--out", f"{self.work}/replay_minari",
                                  "--dataset-id", "lockstep/replay-v0", "--json"))
        with h5py.File(f"{run_dir}/run.h5", "r") as f:
            log = {k: f["episodes"][k][:] for k in ("instance", "length", "return", "step")}
        data = f"{self.work}/replay_minari/lockstep/replay-v0/data/main_data.hdf5"
        by_instance = {0: [], 1: []}
        with h5py.File(data, "r") as f:
            self.assertEqual(len(f), out["episodes"])
            previous_slot = -1
            for k in range(len(f)):
                g = f[f"episode_{k}"]
                self.assertEqual(g.attrs["lockstep_source"], b"replay")
                self.assertGreaterEqual(int(g.attrs["lockstep_replay_slot"]), previous_slot)
                previous_slot = int(g.attrs["lockstep_replay_slot"])
                t = int(g.attrs["total_steps"])
                self.assertEqual(g["observations"].shape, (t + 1, 4))
                ends = g["terminations"][:] | g["truncations"][:]
                self.assertTrue(ends[-1])
                self.assertFalse(ends[:-1].any())
                by_instance[int(g.attrs["lockstep_instance"])].append((t, g["rewards"][:].sum()))
        total = 0
        for i, exported in by_instance.items():
            mine = log["instance"] == i
            logged = list(zip(log["length"][mine].tolist(), log["return"][mine].tolist()))
            self.assertGreaterEqual(len(exported), 3, i)
            self.assertEqual(exported, logged[-len(exported):], i)
            # ... and every complete one the ring still holds: the episode
            # before the first exported one began before the oldest slot.
            total += sum(t for t, _ in exported)
        self.assertLessEqual(total, 3000)
        self.assertGreater(total, 3000 - 2 * 2 * 500)  # at most one cut episode per lane and end
        with open(f"{self.work}/replay_minari/lockstep/replay-v0/data/metadata.json") as f:
            meta = json.load(f)
        self.assertEqual(meta["lockstep_source"], "replay")
        self.assertIn("replay buffer", meta["description"])
        # D4RL from the same replay: the same transitions.
        d4rl = json.loads(lockstep("export", run_dir, "--source", "replay", "--format", "d4rl",
                                   "--out", f"{self.work}/replay_d4rl.hdf5", "--json"))
        self.assertEqual(d4rl["returns"], out["returns"])
        # First E episodes of the same order.
        first = json.loads(lockstep("export", run_dir, "--source", "replay", "--format", "d4rl",
                                    "--episodes", 3, "--out", f"{self.work}/replay3.hdf5", "--json"))
        self.assertEqual(first["returns"], out["returns"][:3])

    def test_replay_source_refusals_and_minatar_bits(self):
        plain = f"{self.work}/dqn_plain"
        lockstep("train", f"{CONFIGS}/dqn/cartpole.toml", "--out", plain, "--total-steps", 3000,
                 "--set", "dqn.learning_starts=1000")
        for run_dir, extra, message in (
                (plain, (), "dqn.keep_end_obs = true"),
                (self.run_dir, (), "has no replay buffer"),
                (plain, ("--policy", "random"), "--policy must be latest or checkpoint"),
                (plain, ("--source", "memory"), "--source must be policy or replay")):
            args = ["export", run_dir, "--format", "d4rl", "--out", f"{self.work}/refused.hdf5"]
            args += ["--source", "replay"] if "--source" not in extra else []
            p = subprocess.run([LOCKSTEP, *args, *extra], capture_output=True, text=True)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(message, p.stderr)
            self.assertFalse(os.path.exists(f"{self.work}/refused.hdf5"))
        # MinAtar: bit-packed frames back to the game's 0/1 grids.
        run_dir = f"{self.work}/dqn_breakout"
        lockstep("train", f"{CONFIGS}/dqn/minatar_breakout.toml", "--out", run_dir,
                 "--total-steps", 3000, "--set", "num_envs=4", "--set", "dqn.buffer_size=2000",
                 "--set", "dqn.learning_starts=1000", "--set", "dqn.iteration_steps=500",
                 "--set", "dqn.keep_end_obs=true")
        lockstep("export", run_dir, "--source", "replay", "--format", "minari",
                 "--out", f"{self.work}/breakout_replay", "--dataset-id", "lockstep/br-v0")
        with h5py.File(f"{self.work}/breakout_replay/lockstep/br-v0/data/main_data.hdf5") as f:
            self.assertGreater(len(f), 0)
            for g in f.values():
                obs = g["observations"][:]
                self.assertEqual(obs.dtype, np.uint8)
                self.assertEqual(obs.shape[1:], (10, 10, 4))
                self.assertTrue(set(np.unique(obs)) <= {0, 1})
                self.assertTrue((obs[:, 9, :, 0].sum(axis=1) == 1).all())  # one paddle cell

    def test_random_policy_and_bad_input(self):
        out = json.loads(lockstep("export", self.run_dir, "--format", "d4rl", "--steps", 5000,
                                  "--policy", "random", "--out", f"{self.work}/random.hdf5", "--json"))
        self.assertGreaterEqual(out["transitions"], 5000)
        self.assertLess(out["mean_return"], 60)  # a random CartPole policy lasts about 22 steps
        for args, message in (
                (("--format", "parquet", "--episodes", 1), "--format must be minari or d4rl"),
                (("--format", "d4rl"), "give one of --episodes E or --steps S"),
                (("--format", "d4rl", "--episodes", 1, "--policy", "checkpoint:step_7"), "no such checkpoint"),
                (("--format", "minari", "--episodes", 1, "--dataset-id", "nover"), "must be namespace/name-vN"),
                (("--format", "d4rl", "--episodes", 1, "--compression", "lzma"), "--compression must be none or gzip")):
            p = subprocess.run([LOCKSTEP, "export", self.run_dir, *map(str, args)], capture_output=True, text=True)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(message, p.stderr)


if __name__ == "__main__":
    LOCKSTEP, CONFIGS = sys.argv[1], sys.argv[2]
    unittest.main(argv=sys.argv[:1], verbosity=2)
