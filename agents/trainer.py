"""The one training loop of the project's SACs (single-agent SAC, MASAC, ISAC).

An algorithm file (``agents/sac.py``, ``agents/masac.py``) defines an :class:`Algorithm` — its env,
networks, losses and optimisers, what a replay transition keeps and how the policy acts — and
:func:`train` does everything else, the same way for all of them:

* collection: one env in this process, ``env.step`` by ``env.step``, or ``env_workers`` envs in worker
  processes stepped side by side in rounds of one episode each (:mod:`agents.envpool`); SB2's uniform random
  actions (drawn from the env's action spec) for the first ``learning_starts`` steps, the exploring policy after;
* updates: every ``train_freq`` steps, ``gradient_steps`` times: a uniform batch from the replay buffer,
  one backward pass through the algorithm's summed loss, a step of every optimiser, and a soft update
  of the target critics every ``target_update_interval`` gradient steps;
* logging: one ``train.csv`` row per episode and the same scalars to TensorBoard (``tb/``); an episode
  ended by a physics divergence is not learned from (its last transition is dropped) and is logged
  in ``events.csv`` instead;
* checkpoints between rounds every ``checkpoint_every`` steps (``checkpoint.pt``), exact resume from
  them, a progress bar, ``final.pt`` (no replay buffer: what the evaluator loads) and ``summary.json``.

Exact resume.  A checkpoint holds the networks with their targets and log α, the optimisers' moments,
the filled part of the replay buffer (float32 observations, actions and rewards, boolean flags) with
its write cursor, the Python, NumPy and torch RNGs and every env's generator.  Checkpoints fall between
rounds, where every env stands at an episode end, and the scene is rebuilt at every reset, so those generators
(each draws its env's next object and scene seed) are all the env state there is.  With one torch thread
(``num_threads=1``) a resumed run makes the uninterrupted run's updates bit for bit.

Kill safety.  Checkpoints, ``config.json`` and ``summary.json`` are written atomically (temp file,
then rename); the temp file of a write cut short by a kill is removed at the next start.  CSV rows
are appended as they happen: a resume drops the rows past its checkpoint (and a half-written last
line) and TensorBoard hides the events past it, so a resumed run logs every episode once.
"""

from __future__ import annotations

import abc
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, ClassVar, Sequence

import numpy as np
import torch

from agents.common import (CheckpointError, RunLogger, TrainConfig, config_from_dict, load_checkpoint, load_state_checked,
                           rng_state, save_checkpoint, seed_everything, set_rng_state, truncate_csv)
from agents.envpool import make_envs
from multifinger.atomic import atomic_write_json
from multifinger.config import config_diff

CHECKPOINT_NAME = "checkpoint.pt"  # latest resumable state
FINAL_NAME = "final.pt"  # the finished run (no replay buffer): what the evaluator loads
TRAIN_CSV = "train"  # one row per episode in <out>/train.csv
EVENTS_CSV = "events"  # physics divergences in <out>/events.csv
CHECKPOINT_FORMAT = 2  # the layout written by train(); a resume refuses any other
LIFTED_M = 0.03  # ours: train.csv's "lifted" column counts an episode whose object rose at least this high
# settings a resume may change (all others must equal the checkpoint's)
RESUMABLE_FIELDS = frozenset({"total_steps", "checkpoint_every", "save_buffer", "num_threads", "progress"})
_RUN_FILES = (CHECKPOINT_NAME, FINAL_NAME, "config.json", "summary.json", f"{TRAIN_CSV}.csv", f"{EVENTS_CSV}.csv")
_TRAINER_ENTRIES = frozenset({"kind", "format", "meta", "config", "step", "episode", "wall_s", "optim", "buffer",
                              "rng", "env_rng", "due"})


class Algorithm(abc.ABC):
    """One algorithm as the loop sees it: ``__init__(cfg, **build)`` sets every attribute below."""

    kind: ClassVar[str]  # the checkpoint's "kind"; a resume refuses a checkpoint of another kind
    name: str  # "sac", "masac", "isac": the progress bar and summary.json
    env: Any  # the TorchRL env the loop steps
    raw_env: Any  # the Gymnasium / PettingZoo env inside it (its ``driver.last_info`` fills train.csv)
    build_env: Callable  # ``build_env(seed) -> (env, raw_env)``, picklable: how env workers build their copies
    meta: dict  # what rebuilding the networks needs; a resume refuses a checkpoint with other values
    transition_keys: Sequence  # the entries of a step's TensorDict that the replay buffer keeps
    reward_keys: Sequence  # the rewards among them (scaled by reward_scale); the first is the team reward
    optimisers: dict[str, torch.optim.Optimizer]
    prior: Any = None  # a TensorDict of prior transitions (the transition_keys), or None
    prior_ratio: float = 0.5  # with prior data: the share of every batch drawn from it
    target_updaters: Sequence  # TorchRL ``SoftUpdate`` objects
    log_fields: Sequence[str]  # the statistics :meth:`loss` returns; their episode means are train.csv columns

    @staticmethod
    @abc.abstractmethod
    def rng_of(raw_env) -> np.random.Generator:
        """The generator from which ``raw_env`` draws each episode's object and scene seed."""

    @abc.abstractmethod
    def act(self, td):
        """``td`` with the exploring policy's action(s) (called without gradients, sampling)."""

    @abc.abstractmethod
    def loss(self, batch, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss to back-propagate for one gradient step on ``batch`` at env step ``step``, and its
        statistics (the ``log_fields``)."""

    @abc.abstractmethod
    def state_dict(self) -> dict:
        """The networks' checkpoint entries (what :meth:`load_state_dict` and the evaluator read)."""

    @abc.abstractmethod
    def load_state_dict(self, data: dict, path: Path) -> None:
        """Load :meth:`state_dict`'s entries from checkpoint ``data``, read from ``path``."""


# ====================================================================== replay buffer
def make_buffer(cfg: TrainConfig):
    """A uniform replay buffer of ``buffer_size`` transitions in a ``LazyTensorStorage`` (batches sized at sampling)."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    return ReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size))


def buffer_state(rb) -> dict | None:
    """The transitions in ``rb`` (copied out of the preallocated storage: only the filled part) and its
    writer's cursor; ``None`` when it is empty."""
    n = len(rb)
    if n == 0:
        return None
    return {"transitions": rb.storage[:n].clone().state_dict(), "writer": rb.writer.state_dict()}


def load_buffer_state(rb, state: dict) -> None:
    """Refill an empty ``rb`` from :func:`buffer_state` (same slots, same cursor)."""
    from tensordict import TensorDict

    rb.extend(TensorDict().load_state_dict(state["transitions"], strict=False))
    rb.writer.load_state_dict(state["writer"])


# ====================================================================== resume
def _load_for_resume(src: Path, kind: str) -> dict:
    """The checkpoint to resume from: it must exist and be of ``kind`` and of this version's format."""
    data = load_checkpoint(src, kind=kind)
    if data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {src} has format {data.get('format', 1)}, this version resumes format "
                              f"{CHECKPOINT_FORMAT} only (its policy still evaluates)")
    return data


def _check_resumable(data: dict, src: Path, meta: dict, cfg: TrainConfig) -> None:
    """Refuse a checkpoint whose network layout (``meta``) or settings differ from this run's."""
    saved_meta = data.get("meta", {})
    bad = [f"{k}: checkpoint has {saved_meta.get(k)!r}, this run needs {v!r}" for k, v in meta.items()
           if saved_meta.get(k) != v]
    if bad:
        raise CheckpointError(f"checkpoint {src} is incompatible with this run: " + "; ".join(bad))
    saved = config_from_dict(type(cfg), data["config"])  # either layout; settings newer than it at their defaults
    now, then = config_diff(cfg, saved), config_diff(saved, cfg)
    bad = [f"{k}: checkpoint {then[k]!r} vs run {v!r}" for k, v in now.items() if k not in RESUMABLE_FIELDS]
    if bad:
        raise CheckpointError(f"checkpoint {src} was written with other settings: " + "; ".join(bad))


def _restore(data: dict, src: Path, algo: Algorithm, rb, cfg: TrainConfig) -> tuple[int, int, float, list[dict]]:
    """Put checkpoint ``data`` into the freshly built ``algo`` and empty ``rb``; returns (step, episode, wall_s)
    and the envs' generator states."""
    _check_resumable(data, src, algo.meta, cfg)
    algo.load_state_dict(data, src)
    for name, opt in algo.optimisers.items():
        load_state_checked(opt, data["optim"][name], f"{name} optimiser", src)
    if data["buffer"] is not None:
        load_buffer_state(rb, data["buffer"])
    set_rng_state(data["rng"])
    env_rng = json.loads(data["env_rng"])  # one env's state (an in-process run) or a list of them (env workers)
    return int(data["step"]), int(data["episode"]), float(data["wall_s"]), env_rng if isinstance(env_rng, list) \
        else [env_rng]


def _prepare_folder(out: Path, cfg: TrainConfig, resumed_step: int | None) -> None:
    """Remove what a killed process left behind — temp files of cut-short writes, CSV rows past the checkpoint
    (all rows for a fresh run) — and write ``config.json``."""
    out.mkdir(parents=True, exist_ok=True)
    for name in _RUN_FILES:
        for tmp in out.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)
    for name in (TRAIN_CSV, EVENTS_CSV):
        if resumed_step is None:
            (out / f"{name}.csv").unlink(missing_ok=True)
        else:
            truncate_csv(out / f"{name}.csv", resumed_step)
    atomic_write_json(out / "config.json", cfg.to_dict())


# ====================================================================== the loop
def train(cfg: TrainConfig, algorithm: type[Algorithm], out_dir: str | Path, resume: bool | str = False,
          **build: Any) -> dict:
    """Train (or resume) ``algorithm(cfg, **build)`` into ``out_dir``; returns the summary (also ``summary.json``).

    ``resume=True`` continues from ``out_dir/checkpoint.pt`` (an error if it is missing), a path
    continues from that file; ``resume=False`` refuses a folder that already holds a checkpoint.
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

    from multifinger.task import PHYSICS_ERROR

    out = Path(out_dir)
    ckpt_path = out / CHECKPOINT_NAME
    if not resume and ckpt_path.exists():
        raise CheckpointError(f"{ckpt_path} exists: pass resume=True (--resume) to continue it, or another --out")
    src = None if not resume else (ckpt_path if resume is True else Path(resume))
    data = _load_for_resume(src, algorithm.kind) if src is not None else None  # fails before the env is built

    # ---- build everything (a resume builds the same objects, then overwrites their state)
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    algo = algorithm(cfg, **build)
    rb = make_buffer(cfg)
    step, episode, wall_before, env_states = _restore(data, src, algo, rb, cfg) if data is not None else (0, 0, 0.0,
                                                                                                         None)
    due: list[int] = list(data.get("due", [])) if data is not None else []  # env steps whose updates are pending
    _prepare_folder(out, cfg, step if data is not None else None)
    logger = RunLogger(out, purge_step=step + 1)
    t0 = time.perf_counter()  # the wall-clock of a run counts its env workers' start
    envs = make_envs(algo, cfg)
    if env_states is not None:
        envs.set_rng_states(env_states)

    def wall() -> float:
        return wall_before + time.perf_counter() - t0

    def checkpoint(path: Path, with_buffer: bool) -> None:
        models = algo.state_dict()
        assert not _TRAINER_ENTRIES & set(models), "an algorithm's entries must not replace the trainer's"
        states = envs.rng_states()
        env_rng = json.dumps(states[0] if cfg.env_workers == 0 else states)
        save_checkpoint(path, {
            "kind": algo.kind, "format": CHECKPOINT_FORMAT, "meta": algo.meta, "config": cfg.to_dict(),
            "step": step, "episode": episode, "wall_s": wall(),
            "optim": {k: o.state_dict() for k, o in algo.optimisers.items()},
            "buffer": buffer_state(rb) if with_buffer else None,
            "rng": rng_state(), "env_rng": env_rng, "due": list(due), **models})

    def new_round() -> list:
        """Every env's first observation of its next episode (resets that diverged are logged and retried)."""
        tds = []
        for td, errors in envs.reset_all(meanwhile=run_due):
            for error in errors:
                logger.log(EVENTS_CSV, {"step": step + 1, "episode": episode, "event": f"reset_{PHYSICS_ERROR}",
                                        "error": error}, step + 1)
            tds.append(td)
        return tds

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.total_steps, initial=step, desc=f"{algo.name} seed {cfg.seed}", unit="step",
                   smoothing=0.05)

    # ---- batches: uniform from the online buffer, or (with prior data) RLPD's mix of prior and online transitions
    prior = algo.prior
    if prior is not None:
        prior = prior.select(*algo.transition_keys).clone()
        for k in algo.reward_keys:
            prior[k] = prior[k] * cfg.reward_scale
        n_prior = int(round(cfg.batch_size * algo.prior_ratio))
    min_online = cfg.batch_size if prior is None else 1  # with prior data, updates start with the first transition

    def sample():
        if prior is None:
            return rb.sample(cfg.batch_size)
        online = rb.sample(cfg.batch_size - n_prior)
        return torch.cat([online, prior[torch.randint(len(prior), (n_prior,))]], 0)

    def update(at: int) -> None:
        """The gradient steps due after env step ``at``; their statistics go to every episode in progress."""
        for g in range(cfg.gradient_steps):
            stats = gradient_step(algo, sample(), at, soft_update=(at + g) % cfg.target_update_interval == 0)
            for k in running:
                ep_stats[k].append(stats)

    def learn() -> None:
        """Update after env step ``step`` if updates are due: now with the env in this process; with env workers,
        while they run their next steps (``run_due``), so that the policy acts one round behind the updates."""
        if step < cfg.learning_starts or step % cfg.train_freq or len(rb) < min_online:
            return
        if cfg.env_workers:
            due.append(step)
        else:
            update(step)

    def run_due() -> None:
        while due:
            update(due.pop(0))

    # ---- rounds: every env runs one episode; act → step → store → learn per transition; between rounds, log
    # ---- the ended episodes' rows as they end, checkpoint, start the next round
    next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    n_envs = envs.n
    running = list(range(n_envs))
    ep_reward, ep_len, ep_stats = [0.0] * n_envs, [0] * n_envs, [[] for _ in range(n_envs)]
    tds = new_round()
    while step < cfg.total_steps:
        for i, k in enumerate(running):
            if step + i < cfg.learning_starts:  # SB2: uniform random actions before learning starts
                tds[k].update(algo.env.full_action_spec.rand())
            else:
                with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                    tds[k] = algo.act(tds[k])
        results = envs.step({k: tds[k] for k in running}, meanwhile=run_due)
        for k in list(running):
            if step >= cfg.total_steps:
                break
            td, info = results[k]
            if info["reason"] == PHYSICS_ERROR:  # the driver ended the episode: no transition, no row
                logger.log(EVENTS_CSV, {"step": step + 1, "episode": episode, "event": PHYSICS_ERROR,
                                        "error": info["error"]}, step + 1)
                running.remove(k)
                continue
            step += 1
            ep_len[k] += 1
            ep_reward[k] += float(td[algo.reward_keys[0]].reshape(-1)[0])
            tr = td.select(*algo.transition_keys).apply(lambda x: x.float() if x.is_floating_point() else x)
            if cfg.reward_scale != 1.0:
                for key in algo.reward_keys:
                    tr[key] = tr[key] * cfg.reward_scale
            rb.add(tr)
            learn()
            if bar is not None:
                bar.update(1)
                if step % 10 == 0:
                    bar.set_postfix(ep=episode, ep_reward=f"{ep_reward[k]:.0f}", refresh=False)
            done = bool(td["next", "done"])
            tds[k] = step_mdp(td)
            if done:
                row = {"step": step, "episode": episode, "episode_reward": ep_reward[k], "episode_length": ep_len[k],
                       **_outcome(info), **_means(ep_stats[k], algo.log_fields), "wall_s": wall()}
                logger.log(TRAIN_CSV, row, step)
                episode += 1
                if bar is not None:
                    bar.set_postfix(ep=episode, last_ep_reward=f"{ep_reward[k]:.0f}", lifted=row["lifted"])
                running.remove(k)
        if running and step < cfg.total_steps:
            continue
        if not running:  # the round is over: every env stands at an episode end
            if step >= next_ckpt or step >= cfg.total_steps:
                checkpoint(ckpt_path, cfg.save_buffer)
                next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            if step < cfg.total_steps:
                envs.end_round()
                running = list(range(n_envs))
                ep_reward, ep_len, ep_stats = [0.0] * n_envs, [0] * n_envs, [[] for _ in range(n_envs)]
                tds = new_round()
    if bar is not None:
        bar.close()
    run_due()
    checkpoint(out / FINAL_NAME, with_buffer=False)
    logger.close()
    envs.close()
    if cfg.env_workers:  # the training process's own env only gave the specs
        algo.env.close()
    summary = {"algo": algo.name, "seed": cfg.seed, "steps": step, "episodes": episode, "wall_s": round(wall(), 1),
               "steps_per_s": round(step / wall(), 2) if wall() > 0 else None, "env_workers": cfg.env_workers,
               "final_checkpoint": str((out / FINAL_NAME).resolve()), "config": cfg.to_dict()}
    atomic_write_json(out / "summary.json", summary)
    return summary


def gradient_step(algo: Algorithm, batch, at: int, soft_update: bool) -> dict[str, float]:
    """One backward pass through ``algo``'s summed loss on ``batch`` at env step ``at``, a step of every optimiser
    and, with ``soft_update``, of the target critics; returns the loss's statistics."""
    total, stats = algo.loss(batch, at)
    for o in algo.optimisers.values():
        o.zero_grad(set_to_none=True)
    total.backward()
    for o in algo.optimisers.values():
        o.step()
    if soft_update:
        for u in algo.target_updaters:
            u.step()
    return stats


def _outcome(info: dict) -> dict:
    """train.csv's outcome columns of the episode that just ended (success only where a place phase ran)."""
    return {"success": info["success"], "max_lift_m": info["max_lift_m"],
            "lifted": int(info["max_lift_m"] >= LIFTED_M), "object_id": info["object_id"]}


def _means(stats: list[dict[str, float]], fields: Sequence[str]) -> dict[str, float]:
    """Each field's mean over the episode's gradient steps (NaN before the first update)."""
    return {f: float(np.mean([s[f] for s in stats])) if stats else math.nan for f in fields}


# ====================================================================== entry points
def run_finished(out_dir: str | Path, total_steps: int) -> bool:
    """Whether ``out_dir`` holds a finished run of at least ``total_steps`` steps."""
    p = Path(out_dir) / "summary.json"
    if not p.exists() or not (Path(out_dir) / FINAL_NAME).exists():
        return False
    return json.loads(p.read_text()).get("steps", 0) >= total_steps


def main(args: Any, config_from_args: Callable[[Any], TrainConfig], run: Callable[..., dict]) -> None:
    """``multifinger train``: ``run(config_from_args(args), args.out, resume=args.resume)``, then the summary as one
    JSON line.  A bad setting raises ValueError and a bad checkpoint CheckpointError, before anything is
    trained or written (the command line reports either in one line, exit status 2)."""
    summary = run(config_from_args(args), args.out, resume=bool(args.resume))
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}))
