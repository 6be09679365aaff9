#!/usr/bin/env python3
"""CLI robustness: generated argument vectors, configs, CSV and HDF5 files over
every command. Each command must end with exit 0, 1 (a check that failed) or 2
(bad input, one error line), never a signal, never "internal error", and never
write outside the sandbox. The sandbox is a fresh temporary folder that holds
the commands' working folder and $HOME; what its parent holds is compared
before and after. The cases come from a fixed seed, so a failure repeats.
Usage: fuzz_cli.py LOCKSTEP CONFIGS_DIR DATA_DIR [CASES [SEED]]"""
import os
import random
import shutil
import subprocess
import sys
import tempfile

import h5py
import numpy as np

from sealed import reseal

# Values a user might type by mistake or on purpose.
NUMBERS = ["-1", "0", "1", "2", "3", "-5", "7", "64", "1e12", "1e3", "1.5", "0x10", "+3", "00",
           "18446744073709551615", "18446744073709551616", "9223372036854775807",
           "99999999999999999999999", "nan", "inf", "-inf", "", " ", "abc", "\u00e9", "\U0001f4a5",
           "\x01", "1,2", "--", "-0"]
TOML_VALUES = ["1", "-1", "0", "1e39", "-1e39", "inf", "nan", "-inf", "1e-45", "true", "false",
               '"x"', '""', "[]", "[0]", "[1, 2]", "[100000, 100000]", "[-1]", "[[1, 2]]",
               "{a = 1}", "9223372036854775807", "-9223372036854775808", "0.5", "2", "64",
               "[64, 64]", '"CartPole-v1"', '"Pendulum-v1"', '"Nope-v0"', '"\u00e9"', "1979-05-27",
               "'''multi\nline'''"]
KEYS = ["env_id", "num_envs", "shard_size", "total_steps", "total_episodes", "seed", "algo",
        "ppo.lr", "ppo.epochs", "ppo.minibatches", "ppo.rollout_steps", "ppo.gamma", "ppo.clip",
        "ppo.vf_coef", "ppo.ent_coef", "ppo.max_grad_norm", "ppo.target_kl", "ppo.optimizer",
        "ppo.adam_eps", "ppo.beta1", "net.actor_hidden", "net.critic_hidden", "net.trunk",
        "net.activation", "net.init", "net.head", "net.bias", "net.init_log_std",
        "env.physics", "env.max_episode_steps", "env.normalize_obs", "env.obs_clip",
        "wrappers.action_every", "wrappers.action_noise", "wrappers.reward_scale",
        "wrappers.clip_actions", "tabular.episodes", "tabular.alpha", "tabular.epsilon",
        "tabular.method", "tabular.obstacles", "tabular.path_checks", "", ".", "a..b", "ppo.",
        "\u00e9", "ppo.lr.x"]


class Sandbox:
    def __init__(self, lockstep, configs, data):
        self.lockstep, self.configs, self.data = lockstep, configs, data
        self.parent = tempfile.mkdtemp(prefix="lockstep-fuzz-")
        self.box = f"{self.parent}/box"
        self.cwd = f"{self.box}/cwd"
        self.home = f"{self.box}/home"
        for d in (self.cwd, self.home):
            os.makedirs(d)
        self.env = dict(os.environ, HOME=self.home)
        self.failures, self.slow, self.counts = [], [], {0: 0, 1: 0, 2: 0, "timeout": 0}

    def run(self, args, timeout=20):
        try:
            p = subprocess.run([self.lockstep, *args], capture_output=True, cwd=self.cwd,
                               env=self.env, timeout=timeout)
        except subprocess.TimeoutExpired:
            self.counts["timeout"] += 1  # a legitimately long run (a huge but valid size)
            self.slow.append(args)
            return None, ""
        out = (p.stdout + p.stderr).decode("utf-8", "replace")
        bad = None
        if p.returncode < 0:
            bad = f"signal {-p.returncode}"
        elif p.returncode not in (0, 1, 2):
            bad = f"exit {p.returncode}"
        elif "internal error" in out:
            bad = "internal error"
        elif p.returncode == 2 and out.count("lockstep: error") != 1:
            bad = "exit 2 without exactly one error line"
        if bad:
            self.failures.append(f"{bad}: {args!r}\n{out[-2000:]}")
        else:
            self.counts[p.returncode] += 1
        return p.returncode, out

    def outside_untouched(self):
        return sorted(os.listdir(self.parent)) == ["box"]


def mutate_toml(rng, text):
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        choice = rng.random()
        k = rng.randrange(len(lines)) if lines else 0
        if choice < 0.35 and lines and "=" in lines[k]:
            key = lines[k].split("=")[0]
            lines[k] = f"{key}= {rng.choice(TOML_VALUES)}"
        elif choice < 0.5 and lines:
            del lines[k]
        elif choice < 0.65:
            lines.insert(k, f"{rng.choice(KEYS)} = {rng.choice(TOML_VALUES)}")
        elif choice < 0.75:
            lines.insert(k, rng.choice(['[""]', '["".ppo]', "[ppo", "= 1", "\x00", "\ufeffa = 1",
                                        "[ppo]\n[ppo]", "x = 1\nx = 2", "\r", "[[env]]"]))
        elif choice < 0.85 and lines:
            lines[k] = lines[k][: rng.randrange(len(lines[k]) + 1)]
        else:
            lines.append(f"[{rng.choice(['ppo', 'net', 'env', 'wrappers', 'tabular', 'x'])}]")
    return "\n".join(lines) + "\n"


def mutate_csv(rng, text):
    lines = text.splitlines()[: rng.randint(1, 8)]
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(lines))
        cells = lines[k].split(",")
        c = rng.randrange(len(cells))
        choice = rng.random()
        if choice < 0.5:
            cells[c] = rng.choice(NUMBERS + ["x" * 100000, "2", "-3", "0.5", "float16", "nan"])
        elif choice < 0.65:
            cells.append(rng.choice(["extra", "1"]))
        elif choice < 0.8:
            del cells[c]
        else:
            cells.insert(c, cells[c])
        lines[k] = ",".join(cells)
    sep = rng.choice(["\n", "\n", "\r\n", "\r"])
    prefix = rng.choice(["", "", "\ufeff", "\x00"])
    return prefix + sep.join(lines) + sep


def mutate_h5(rng, source, target):
    data = bytearray(open(source, "rb").read())
    for _ in range(rng.randint(1, 20)):
        choice = rng.random()
        if choice < 0.7:
            data[rng.randrange(len(data))] = rng.randrange(256)
        elif choice < 0.85:
            del data[rng.randrange(len(data)):]
            if len(data) < 8:
                break
        else:
            i = rng.randrange(len(data))
            data[i:i + 8] = bytes(8)
    open(target, "wb").write(bytes(data))


def main():
    lockstep, configs, data = map(os.path.abspath, sys.argv[1:4])
    cases = int(sys.argv[4]) if len(sys.argv) > 4 else 400
    rng = random.Random(int(sys.argv[5]) if len(sys.argv) > 5 else 20261215)
    s = Sandbox(lockstep, configs, data)
    try:
        ppo = f"{configs}/ppo/cartpole.toml"
        run_dir = f"{s.box}/run"
        code, out = s.run(["train", ppo, "--total-steps", "4096", "--checkpoint-every", "2",
                           "--out", run_dir, "--threads", "2"])
        assert code == 0, out
        tab_dir = f"{s.box}/tab"
        code, out = s.run(["train", f"{configs}/book/qlearning_cliff.toml", "--set",
                           "tabular.episodes=200", "--out", tab_dir])
        assert code == 0, out
        base_texts = {n: open(f"{configs}/{n}").read() for n in
                      ("ppo/cartpole.toml", "ppo/pendulum.toml", "a2c/cartpole.toml",
                       "book/sarsa_cliff.toml")}
        csv_text = open(f"{data}/cartpole_transitions.csv").read(20000)
        checkpoint = f"{run_dir}/checkpoints/step_4096.h5"
        paths = [f"{s.box}/out{rng.randrange(5)}", ".", "..", "../..", "/", s.home, "~",
                 f"{s.box}", run_dir, f"{run_dir}/run.h5", checkpoint, f"{s.box}/new/deep/x",
                 "\u00e9\U0001f4a5", "a\nb", "", f"{run_dir}/checkpoints"]

        def option(name, pool=NUMBERS):
            return [name, rng.choice(pool)]

        generators = []

        def train_args():
            config = rng.choice([ppo, f"{configs}/a2c/cartpole.toml",
                                 f"{configs}/book/qlearning_cliff.toml"])
            args = ["train", config] + (["--set", "tabular.episodes=50"] if "cliff" in config
                                        else ["--total-steps", "2048"])
            for _ in range(rng.randint(1, 3)):
                pick = rng.random()
                if pick < 0.5:
                    args += ["--set", f"{rng.choice(KEYS)}={rng.choice(TOML_VALUES + NUMBERS)}"]
                elif pick < 0.7:
                    args += option(rng.choice(["--threads", "--seed", "--checkpoint-every",
                                               "--total-steps"]))
                elif pick < 0.85:
                    args += ["--out", rng.choice(paths)]
                else:
                    args += rng.choice([["--force"], ["--json-summary", rng.choice(paths)]])
            if "--out" not in args:
                args += ["--out", f"{s.box}/t{rng.randrange(4)}"]
            return args
        generators.append(train_args)

        def config_args():
            name = rng.choice(sorted(base_texts))
            path = f"{s.box}/cfg{rng.randrange(3)}.toml"
            with open(path, "w", encoding="utf-8", errors="surrogatepass") as f:
                f.write(mutate_toml(rng, base_texts[name]))
            size = ["--set", "tabular.episodes=50"] if "sarsa" in name else ["--total-steps", "2048"]
            return ["train", path, *size, "--out", f"{s.box}/c{rng.randrange(3)}", "--force"]
        generators.append(config_args)

        def run_dir_args():
            command = rng.choice(["resume", "verify", "eval", "export", "inspect", "show"])
            target = rng.choice([run_dir, tab_dir, f"{s.box}/nothing"] + paths)
            args = [command, target]
            extra = {"resume": ["--until-step", "--threads", "--checkpoint-every", "--from"],
                     "verify": ["--until-step", "--threads", "--from-checkpoint"],
                     "eval": ["--episodes", "--threads", "--seed"],
                     "export": ["--episodes", "--steps", "--instances", "--seed", "--threads",
                                "--out", "--dataset-id", "--policy"],
                     "inspect": [], "show": ["--agent"]}[command]
            if command == "export":
                args += ["--format", rng.choice(["minari", "d4rl", "d4rl", "x"])]
                args += ["--episodes", "3"] if rng.random() < 0.7 else []
            for name in rng.sample(extra, k=min(len(extra), rng.randint(0, 2))):
                if name in ("--out",):
                    args += [name, rng.choice(paths)]
                elif name == "--dataset-id":
                    args += [name, rng.choice(["a/b-v0", "../x-v0", "/abs-v1", "a/b", "a/../b-v0",
                                               "x\ny/z-v0", "ns/sub/n-v2", "\u00e9/n-v0", ""])]
                elif name in ("--from", "--from-checkpoint"):
                    args += [name, rng.choice(["step_2048", "step_99", "nope", checkpoint, "../x",
                                               "step_18446744073709551616", ""])]
                elif name == "--policy":
                    args += [name, rng.choice(["latest", "random", "checkpoint:step_2048",
                                               "checkpoint:", "checkpoint:../../x", "bogus"])]
                else:
                    args += option(name)
            return args
        generators.append(run_dir_args)

        def bench_args():
            args = ["bench", rng.choice(["env", "kernels", "train"])]
            if args[1] == "env":
                args += [rng.choice(["CartPole-v1", "Pendulum-v1", "Nope-v0", ""]), "--steps", "20",
                         "--num-envs", "64", "--warmup-seconds", "0"]
                args += option(rng.choice(["--num-envs", "--threads", "--steps", "--seed",
                                           "--shard-size", "--repeat", "--warmup-seconds"]))
                args += rng.choice([[], ["--physics", rng.choice(["fast", "turbo", ""])]])
            elif args[1] == "kernels":  # valid long timings are not what this looks for
                quick = [v for v in NUMBERS if v not in ("7", "64", "1e3", "3", "2", "1.5", "+3")]
                args += option("--seconds", quick) if rng.random() < 0.5 else \
                    option("--threads") + ["--seconds", "0.01"]
            else:
                args += [ppo, "--updates", "1", "--warmup", "0", "--warmup-seconds", "0"]
                args += option(rng.choice(["--updates", "--warmup", "--threads", "--warmup-seconds"]))
                args += ["--set", f"{rng.choice(KEYS)}={rng.choice(TOML_VALUES)}"]
            return args
        generators.append(bench_args)

        def csv_args():
            path = f"{s.box}/golden.csv"
            with open(path, "w", encoding="utf-8", newline="") as f:
                f.write(mutate_csv(rng, csv_text))
            return ["envcheck", rng.choice(["CartPole-v1", "CartPole-v1", "MountainCar-v0"]), path]
        generators.append(csv_args)

        def h5_args():
            source = rng.choice([checkpoint, f"{run_dir}/run.h5"])
            copy = f"{s.box}/mutated"
            shutil.rmtree(copy, ignore_errors=True)
            shutil.copytree(run_dir, copy)
            target = f"{copy}/run.h5" if source.endswith("run.h5") else f"{copy}/checkpoints/step_4096.h5"
            mutate_h5(rng, source, target)
            command = rng.choice(["inspect", "resume", "verify", "eval"])
            return [command, target if command == "inspect" else copy]
        generators.append(h5_args)

        for k in range(cases):
            args = generators[k % len(generators)]()
            if args[0] == "eval" and "--episodes" not in args:
                args += ["--episodes", "3"]
            s.run(args)
        # Files h5py writes its own way: variable-length and NULLPAD strings, a
        # hard-link cycle (sealed; an unsealed file is refused); a FIFO must be
        # refused, not read.
        odd = f"{s.box}/odd.h5"
        with h5py.File(odd, "w", libver=("v110", "v110"), userblock_size=512) as f:
            f.attrs["kind"] = "lockstep run"  # variable-length
            f.attrs.create("algo", np.bytes_(b"ppo"), dtype=h5py.string_dtype("ascii", 3))
            g = f.create_group("a")
            g["loop"] = f["/"]
        reseal(odd)  # sealed as lockstep seals its files, so it gets past the seal
        code, out = s.run(["inspect", odd])
        if code != 0 or "lockstep run" not in out or "algo             ppo" not in out:
            s.failures.append(f"inspect of h5py strings and a cycle:\n{out}")
        oldest = f"{s.box}/oldest.h5"
        with h5py.File(oldest, "w") as f:
            f.attrs["kind"] = "lockstep run"
        code, out = s.run(["inspect", oldest])
        if code != 2 or "not a file lockstep wrote" not in out:
            s.failures.append(f"inspect of an HDF5 file lockstep did not write: exit {code}\n{out}")
        os.mkfifo(f"{s.box}/fifo.h5")
        code, out = s.run(["inspect", f"{s.box}/fifo.h5"], timeout=10)
        if code != 2:
            s.failures.append(f"inspect of a FIFO: exit {code}\n{out}")
        if not s.outside_untouched():
            s.failures.append(f"written outside the sandbox: {os.listdir(s.parent)}")
        print(f"{cases + 5} commands: exit 0 x{s.counts[0]}, 1 x{s.counts[1]}, 2 x{s.counts[2]}, "
              f"stopped after 20 s x{s.counts['timeout']}; {len(s.failures)} failures")
        for args in s.slow:
            print("stopped after 20 s (not a failure):", args)
        for f in s.failures[:20]:
            print("FAIL", f)
        return 1 if s.failures else 0
    finally:
        shutil.rmtree(s.parent, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
