#!/usr/bin/env python3
"""`lockstep export` checked with the real Minari (0.5.3, tests/requirements.txt)
and Gymnasium, as their users would: list_local_datasets and the `minari list
local` / `minari show` CLI, load_dataset, iterate/sample/filter_episodes,
combine_datasets, recover_environment (the recovered Gymnasium env, put in
each episode's recorded start state, replays the episode's actions to the
same observations, bit for bit), and D4RL's get_dataset/qlearning_dataset
logic on the D4RL export. Run with the venv `make deps` creates; without
Minari it exits 77 (ctest: skipped).
Usage: test_minari.py LOCKSTEP CONFIGS_DIR"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

try:
    import gymnasium as gym
    import h5py
    import minari
    import numpy as np
except ImportError as error:  # a C++-only machine: skipped, not failed
    print(f"skipped: {error} (make deps creates the venv with Minari)")
    sys.exit(77)

LOCKSTEP = CONFIGS = None


def lockstep(*args):
    p = subprocess.run([LOCKSTEP, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise AssertionError(f"{args}: exit {p.returncode}\n{p.stdout}{p.stderr}")
    return p.stdout


class WithMinari(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.work = tempfile.mkdtemp(prefix="lockstep-minari-")
        cls.root = f"{cls.work}/datasets"
        os.environ["MINARI_DATASETS_PATH"] = cls.root  # Minari reads it on every call
        cls.cartpole = f"{cls.work}/cartpole"
        lockstep("train", f"{CONFIGS}/ppo/cartpole.toml", "--out", cls.cartpole, "--total-steps", 46080)
        cls.exported = json.loads(lockstep(
            "export", cls.cartpole, "--format", "minari", "--episodes", 30, "--instances", 8,
            "--out", cls.root, "--dataset-id", "lockstep/cartpole/ppo-v0", "--json"))
        lockstep("export", cls.cartpole, "--format", "minari", "--episodes", 12, "--policy", "random",
                 "--out", cls.root, "--dataset-id", "lockstep/cartpole/random-v0")
        cls.pendulum = f"{cls.work}/pendulum"
        lockstep("train", f"{CONFIGS}/ppo/pendulum.toml", "--out", cls.pendulum, "--total-steps", 4096,
                 "--set", "num_envs=4")
        lockstep("export", cls.pendulum, "--format", "minari", "--episodes", 6, "--instances", 3,
                 "--out", cls.root, "--dataset-id", "lockstep/pendulum/ppo-v0")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.work, ignore_errors=True)

    def minari_cli(self, *args):
        cli = os.path.join(os.path.dirname(sys.executable), "minari")
        p = subprocess.run([cli, *args], capture_output=True, text=True,
                           env={**os.environ, "COLUMNS": "200"})
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        return p.stdout

    def test_list_and_show(self):
        local = minari.list_local_datasets()
        for id in ("lockstep/cartpole/ppo-v0", "lockstep/cartpole/random-v0", "lockstep/pendulum/ppo-v0"):
            self.assertIn(id, local)
        meta = local["lockstep/cartpole/ppo-v0"]
        self.assertEqual(meta["total_episodes"], 30)
        self.assertEqual(meta["author"], ["lockstep"])  # a list of names, not a string's letters
        self.assertEqual(minari.load_dataset("lockstep/cartpole/ppo-v0").storage.metadata["author"], {"lockstep"})
        # env_spec is Gymnasium's own EnvSpec.to_json(), string for string.
        for id, env in (("lockstep/cartpole/ppo-v0", "CartPole-v1"), ("lockstep/pendulum/ppo-v0", "Pendulum-v1")):
            self.assertEqual(local[id]["env_spec"], gym.spec(env).to_json(), id)
        listing = self.minari_cli("list", "local")
        self.assertIn("lockstep/cartpole/ppo-v0", listing)
        self.assertNotIn("l, o, c, k", listing)
        shown = self.minari_cli("show", "lockstep/cartpole/ppo-v0")
        self.assertIn("lockstep/cartpole/ppo-v0", shown)
        self.assertIn("CartPole-v1", shown)

    def test_load_iterate_sample_filter(self):
        ds = minari.load_dataset("lockstep/cartpole/ppo-v0")
        self.assertEqual(ds.total_episodes, 30)
        self.assertEqual(ds.total_steps, self.exported["transitions"])
        self.assertEqual(ds.spec.minari_version, "0.5.3")
        returns = []
        for i, ep in enumerate(ds.iterate_episodes()):
            self.assertEqual(ep.id, i)
            t = len(ep.actions)
            self.assertEqual(ep.observations.shape, (t + 1, 4))
            self.assertTrue(ds.observation_space.contains(ep.observations[0]))
            self.assertTrue(all(ds.action_space.contains(a) for a in ep.actions))
            self.assertEqual(len(ep.infos["x"]), t + 1)  # the reset info, then one per step
            returns.append(float(ep.rewards.sum()))
        self.assertEqual(returns, self.exported["returns"])
        sampled = ds.sample_episodes(5)
        self.assertEqual(len(sampled), 5)
        long = ds.filter_episodes(lambda ep: ep.rewards.sum() >= 300)
        self.assertEqual(long.total_episodes, sum(r >= 300 for r in returns))
        meta = list(ds.storage.get_episode_metadata([0]))[0]
        self.assertEqual(meta["rewards_sum"], returns[0])
        self.assertIsNone(meta.get("seed"))

    def test_combine(self):
        a = minari.load_dataset("lockstep/cartpole/ppo-v0")
        b = minari.load_dataset("lockstep/cartpole/random-v0")
        combined = minari.combine_datasets([a, b], new_dataset_id="lockstep/cartpole/combined-v0")
        self.assertEqual(combined.total_episodes, a.total_episodes + b.total_episodes)
        self.assertEqual(combined.total_steps, a.total_steps + b.total_steps)

    def replay(self, dataset_id, state_names, state_dtype, episodes):
        ds = minari.load_dataset(dataset_id)
        env = ds.recover_environment()
        checked = 0
        for ep in list(ds.iterate_episodes())[:episodes]:
            env.reset(seed=0)
            # The episode's start state, from infos (lockstep's resets are not
            # Gymnasium seeds): then the actions must give the same observations.
            env.unwrapped.state = np.array([ep.infos[n][0] for n in state_names], dtype=state_dtype)
            for t, action in enumerate(ep.actions):
                obs, reward, terminated, truncated, _ = env.step(action)
                np.testing.assert_array_equal(obs, ep.observations[t + 1], f"{dataset_id} step {t}")
                self.assertEqual(reward, ep.rewards[t])
                self.assertEqual(terminated, ep.terminations[t])
                self.assertEqual(truncated, ep.truncations[t])
                checked += 1
        env.close()
        return checked

    def test_recover_environment_replays_the_episodes(self):
        self.assertGreater(
            self.replay("lockstep/cartpole/ppo-v0", ("x", "x_dot", "theta", "theta_dot"), np.float64, 10),
            1000)
        # Continuous: the stored actions are the executed (clipped) ones, so
        # Gymnasium's own clip changes nothing; 200-step episodes end truncated.
        self.assertEqual(self.replay("lockstep/pendulum/ppo-v0", ("theta", "theta_dot"), np.float64, 6),
                         1200)

    def test_a_replay_export_loads_and_its_episodes_replay(self):
        # export --source replay: a DQN run's stored training episodes, loaded
        # by Minari; CartPole's observations are its state in float32, so the
        # recovered env, started from observation 0, gives the next ones
        # within float32 rounding and the same rewards and ends.
        run_dir = f"{self.work}/dqn"
        lockstep("train", f"{CONFIGS}/dqn/cartpole.toml", "--out", run_dir, "--total-steps", 6000,
                 "--set", "dqn.learning_starts=1000", "--set", "dqn.buffer_size=4000",
                 "--set", "dqn.keep_end_obs=true")
        lockstep("export", run_dir, "--source", "replay", "--format", "minari", "--out", self.root,
                 "--dataset-id", "lockstep/cartpole/dqn-replay-v0")
        ds = minari.load_dataset("lockstep/cartpole/dqn-replay-v0")
        self.assertGreater(ds.total_episodes, 5)
        env = ds.recover_environment()
        for ep in ds.iterate_episodes():
            self.assertIsNone(ep.infos or None)
            env.reset(seed=0)
            env.unwrapped.state = ep.observations[0].astype(np.float64)
            for t, action in enumerate(ep.actions[:20]):
                obs, reward, terminated, _, _ = env.step(action)
                np.testing.assert_allclose(obs, ep.observations[t + 1], rtol=0, atol=1e-5)
                self.assertEqual(reward, ep.rewards[t])
                self.assertEqual(terminated, ep.terminations[t])
        env.close()

    def test_d4rl_get_dataset_and_qlearning_dataset(self):
        path = f"{self.work}/cartpole_d4rl.hdf5"
        lockstep("export", self.cartpole, "--format", "d4rl", "--steps", 5000, "--out", path)
        # D4RL's get_dataset: every dataset in the file (groups walked), none of its attributes.
        data = {}
        with h5py.File(path, "r") as f:
            f.visititems(lambda name, obj: data.__setitem__(name, obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
        for key in ("observations", "next_observations", "actions", "rewards", "terminals", "timeouts",
                    "infos/x", "metadata/algorithm", "metadata/env_id"):
            self.assertIn(key, data)
        n = len(data["rewards"])
        self.assertGreaterEqual(n, 5000)
        # qlearning_dataset's logic: transitions i -> i + 1, skipping the
        # step that ends in a timeout (its successor starts a new episode).
        obs, next_obs, kept = [], [], 0
        for i in range(n - 1):
            if data["timeouts"][i]:
                continue
            obs.append(data["observations"][i])
            next_obs.append(data["observations"][i + 1])
            kept += 1
        terminal = np.flatnonzero(data["terminals"][: n - 1] & ~data["timeouts"][: n - 1])
        inside = np.flatnonzero(~(data["terminals"][: n - 1] | data["timeouts"][: n - 1]))
        self.assertEqual(kept, n - 1 - int(data["timeouts"][: n - 1].sum()))
        # Inside an episode, obs[i + 1] is the stored next observation; after
        # a termination the next row is another episode's (D4RL keeps it, and
        # its terminal flag stops the bootstrap).
        np.testing.assert_array_equal(data["observations"][inside + 1], data["next_observations"][inside])
        self.assertGreater(len(terminal), 0)


if __name__ == "__main__":
    LOCKSTEP, CONFIGS = sys.argv[1], sys.argv[2]
    unittest.main(argv=sys.argv[:1], verbosity=2)
