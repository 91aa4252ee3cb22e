"""Training throughput: env steps per second of a recipe with 0, 1 and 2 env workers, and of Stable-Baselines3's SAC.

    python scripts/bench_training.py [--config paper-sac] [--steps 1000] [--workers 0 1 2] [--repeats 3] [--sb3] [--compile] [--fused]
    python scripts/bench_training.py --updates 500 [--sb3] [--compile] [--fused]   # the learner alone: ms per gradient step

Each setting trains the recipe (``multifinger train --config C --steps N --set env_workers=K``) into a fresh
temporary folder, the settings taking turns so that a change of machine load spreads over all of them; the
figure is the trainer's own steps per second (its wall-clock counts the env workers' start, not the imports).
``--sb3`` adds Stable-Baselines3's SAC (``pip install stable-baselines3``; not a dependency of the package) on
the same Gymnasium env with the recipe's settings: the same episodes' mode, network sizes, buffer, batch,
learning rate, start and entropy coefficient, one torch thread; with 2 in ``--workers`` also with two envs in
SB3's ``SubprocVecEnv`` (one gradient step per transition).  SB3's time counts the start of its envs, as ours
counts the start of the env workers.  ``--fused`` times each of our settings also with ``loss=fused`` (the batched critic ensemble of
agents/ensemble.py).  ``--compile`` times each of our settings also with ``compile=true``; its
wall-clock counts the compilation, which the first process on a machine pays in full and later ones mostly
read from torch's on-disk cache.  The table gives each setting's median and its ratio to the in-process run;
the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import tempfile
import time

import torch

from agents.train_cli import ALGOS, build_run_config


def ours(config: str, steps: int, workers: int, sets: list[str]) -> float:
    """Steps per second of one run of ``config`` with ``workers`` env workers (``sets``: more ``--set`` options)."""
    with tempfile.TemporaryDirectory() as d:
        cfg = build_run_config(["--config", config, "--steps", str(steps), "--no-progress", "--out", d,
                                "--set", f"env_workers={workers}", *sets])
        summary = importlib.import_module(ALGOS[cfg.algo].partition(":")[0]).train(cfg, d)
    return summary["steps"] / summary["wall_s"]


def _soft_grasp_env(cfg):
    from envs.soft_grasp import SoftGraspEnv

    return SoftGraspEnv(split=cfg.split, mode=cfg.train_mode, task_config=cfg.task_config())


def _sb3_sac(cfg, env, **settings):
    """Stable-Baselines3's SAC on ``env`` with the recipe's network, buffer, batch, learning rate, targets and
    entropy coefficient (``settings``: further SAC arguments)."""
    from stable_baselines3 import SAC

    return SAC("MlpPolicy", env, learning_rate=cfg.lr, buffer_size=cfg.buffer_size, batch_size=cfg.batch_size,
               tau=cfg.tau, gamma=cfg.gamma, ent_coef=f"auto_{cfg.alpha_init}",
               policy_kwargs={"net_arch": list(cfg.hidden)}, seed=cfg.seed, device="cpu", verbose=0, **settings)


def sb3(config: str, steps: int, n_envs: int) -> float:
    """Steps per second of Stable-Baselines3's SAC on the recipe's Gymnasium env and settings; with ``n_envs`` > 1
    in a ``SubprocVecEnv``, making ``n_envs`` gradient steps per vector step (one per transition, as ours)."""
    import functools

    from stable_baselines3.common.vec_env import SubprocVecEnv

    cfg = build_run_config(["--config", config, "--steps", str(steps), "--no-progress", "--out", "unused"])
    if cfg.algo != "sac" or cfg.num_critics != 2 or cfg.prior_data is not None:
        raise SystemExit(f"bench_training: --sb3 compares plain twin-critic SAC, not the recipe {config}")
    torch.set_num_threads(cfg.num_threads)
    if n_envs == 1:  # built before the clock starts, as our in-process env
        env = _soft_grasp_env(cfg)
    t = time.perf_counter()
    if n_envs > 1:
        env = SubprocVecEnv([functools.partial(_soft_grasp_env, cfg)] * n_envs, start_method="spawn")
    model = _sb3_sac(cfg, env, learning_starts=cfg.learning_starts, train_freq=cfg.train_freq,
                     gradient_steps=cfg.gradient_steps * n_envs, target_update_interval=cfg.target_update_interval)
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t
    env.close()
    return steps / wall


def ours_updates(config: str, n: int, sets: list[str]) -> float:
    """Milliseconds per gradient step of the recipe's learner (any algorithm; ``sets``: its ``--set`` options), on a
    buffer of 2,000 random transitions; a compiled loss (``compile=true``) is compiled before the clock starts."""
    from agents.trainer import gradient_step, make_buffer

    with tempfile.TemporaryDirectory() as d:
        cfg = build_run_config(["--config", config, "--no-progress", "--out", d, *sets])
    torch.set_num_threads(cfg.num_threads)
    algo = importlib.import_module(ALGOS[cfg.algo].partition(":")[0]).ALGORITHM(cfg)
    rb = make_buffer(cfg)
    fake = algo.env.fake_tensordict().select(*algo.transition_keys).expand(2000).clone()
    rb.extend(fake.apply(lambda x: torch.randn(x.shape) if x.is_floating_point() else x))
    for i in range(10):  # warm-up (and compilation)
        gradient_step(algo, rb.sample(cfg.batch_size), 10**6, soft_update=True)
    t = time.perf_counter()
    for i in range(n):
        gradient_step(algo, rb.sample(cfg.batch_size), 10**6, soft_update=True)
    algo.env.close()
    return 1000 * (time.perf_counter() - t) / n


def sb3_updates(config: str, n: int) -> float:
    """Milliseconds per gradient step of Stable-Baselines3's SAC with the recipe's settings, on a buffer of 2,000
    random transitions."""
    import numpy as np
    from stable_baselines3.common.logger import configure

    cfg = build_run_config(["--config", config, "--no-progress", "--out", "unused"])
    torch.set_num_threads(cfg.num_threads)
    env = _soft_grasp_env(cfg)
    model = _sb3_sac(cfg, env)
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    for _ in range(2000):
        model.replay_buffer.add(rng.standard_normal((1, obs_dim)), rng.standard_normal((1, obs_dim)),
                                rng.uniform(-1, 1, (1, act_dim)), rng.standard_normal(1), np.zeros(1), [{}])
    model.train(gradient_steps=10, batch_size=cfg.batch_size)  # warm-up
    t = time.perf_counter()
    model.train(gradient_steps=n, batch_size=cfg.batch_size)
    env.close()
    return 1000 * (time.perf_counter() - t) / n


def main() -> None:
    """Print the table and one JSON line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="paper-sac", help="recipe (configs/ name or YAML path)")
    p.add_argument("--steps", type=int, default=1000, help="env steps per run")
    p.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2], help="env_workers settings to time")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sb3", action="store_true", help="also time Stable-Baselines3's SAC")
    p.add_argument("--compile", action="store_true", help="time each of our settings also with compile=true")
    p.add_argument("--fused", action="store_true", help="time each of our settings also with loss=fused")
    p.add_argument("--updates", type=int, default=0, metavar="N",
                   help="time N gradient steps of the learner alone instead (ours; SB3's too with --sb3)")
    a = p.parse_args()
    variants = {"ours": []} | ({"ours compiled": ["--set", "compile=true"]} if a.compile else {}) | (
        {"ours fused": ["--set", "loss=fused"]} if a.fused else {})
    if a.updates:
        times = {k: [] for k in [*variants, *(["SB3"] if a.sb3 else [])]}
        for r in range(a.repeats):
            for k, sets in variants.items():
                times[k].append(ours_updates(a.config, a.updates, sets))
            if a.sb3:
                times["SB3"].append(sb3_updates(a.config, a.updates))
            print(f"repeat {r}: " + ", ".join(f"{k} {v[-1]:.2f} ms" for k, v in times.items()), flush=True)
        med = {k: statistics.median(v) for k, v in times.items()}
        print(", ".join(f"{k}: median {m:.2f} ms per gradient step" for k, m in med.items()))
        print(json.dumps({"config": a.config, "updates": a.updates, "ms_per_gradient_step": times,
                          "median_ms": {k: round(m, 3) for k, m in med.items()}}))
        return
    sb3_envs = [1, 2] if 2 in a.workers else [1]
    names = [f"{k}, env_workers={w}" for k in variants for w in a.workers] + (
        [f"SB3 SAC, {n} env" for n in sb3_envs] if a.sb3 else [])
    runs: dict[str, list[float]] = {n: [] for n in names}
    for r in range(a.repeats):
        for k, sets in variants.items():
            for w in a.workers:
                runs[f"{k}, env_workers={w}"].append(ours(a.config, a.steps, w, sets))
        if a.sb3:
            for n in sb3_envs:
                runs[f"SB3 SAC, {n} env"].append(sb3(a.config, a.steps, n))
        print(f"repeat {r}: " + ", ".join(f"{n} {v[-1]:.2f}" for n, v in runs.items()), flush=True)
    med = {n: statistics.median(v) for n, v in runs.items()}
    base = med[names[0]]
    print(f"{'setting':33s} {'median steps/s':>15s} {'vs ' + names[0]:>24s}")
    for n in names:
        print(f"{n:33s} {med[n]:15.2f} {med[n] / base:23.2f}x")
    print(json.dumps({"config": a.config, "steps": a.steps, "repeats": a.repeats,
                      "steps_per_s": {n: [round(x, 3) for x in v] for n, v in runs.items()},
                      "median_steps_per_s": {n: round(m, 3) for n, m in med.items()},
                      "ratio_to_first": {n: round(m / base, 3) for n, m in med.items()}}))


if __name__ == "__main__":
    main()
