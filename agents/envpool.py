"""The training envs the loop of :mod:`agents.trainer` steps: one in its own process, or K in worker processes.

``env_workers = 0`` (the default) keeps the one env in the training process.  ``env_workers = K ≥ 1`` runs K
copies of it, each in a worker process (started with ``spawn``, like the evaluator's), so that their episodes'
physics runs on K cores while the training process learns: the updates due after a round's steps run while the
workers make the next steps (or resets), so the policy acts with the parameters of one round before.  The loop drives them in *rounds*: every
env starts an episode, each is stepped until its episode ends (an env whose episode ended first waits for the
others), and the next round starts when all have ended.  Rounds keep a run exact: checkpoints fall between
rounds, where every env stands at an episode end, so the K envs' generators (each draws its episodes' objects
and scene seeds) are the whole env state to save, as with one env.

Worker env ``k`` is seeded with the run's seed for ``k = 0`` (so one worker replays the in-process env's
episodes) and with a seed derived from (seed, k) otherwise, so that no two runs' workers draw the same
episodes.  A worker is replaced by a fresh process every RECYCLE_EPISODES episodes, between rounds, with its
generator carried over: Bullet's LCP solver keeps memory per solve that only the end of the process returns
(docs/results/reproducibility.md), and episodes do not depend on the process that runs them, so replacing it
changes no result.
"""

from __future__ import annotations

import io
import multiprocessing as mp
import pickle
from typing import Any, Callable

import numpy as np
import torch

from agents.common import RECYCLE_EPISODES

MAX_RESET_TRIES = 10  # resets in a row that may diverge before the run stops


def worker_seed(seed: int, k: int) -> int:
    """The seed of env ``k`` of a run seeded ``seed``: the run's own for k = 0, one derived from both otherwise."""
    return seed if k == 0 else int(np.random.SeedSequence([seed, k]).generate_state(1)[0] >> 1)


def reset_env(env) -> tuple[Any, list[str]]:
    """``env.reset()``, retried while it diverges (each try draws another object and seed): the first observation
    and the messages of the tries that diverged."""
    from multifinger.scene import PhysicsDivergenceError

    errors = []
    for _ in range(MAX_RESET_TRIES):
        try:
            return env.reset(), errors
        except PhysicsDivergenceError as exc:
            errors.append(str(exc))
    raise RuntimeError(f"{MAX_RESET_TRIES} resets in a row diverged; the last: {errors[-1]}")


def step_env(env, raw_env, td) -> tuple[Any, dict]:
    """``env.step(td)`` and what the loop logs of it: the driver's ``reason`` / ``error`` (a physics divergence
    ends an episode without a transition) and, for train.csv, the episode's outcome so far."""
    td = env.step(td)
    driver = getattr(raw_env, "driver", None)  # test envs without the project's driver have no info
    info = driver.last_info if driver is not None else {}
    return td, {"reason": info.get("reason"), "error": info.get("error", ""),
                "success": info.get("success", "") if driver is not None and driver.mode != "train" else "",
                "max_lift_m": float(info.get("max_lift_m", np.nan)), "object_id": info.get("object_id", -1)}


def _run(meanwhile: Callable | None) -> None:
    if meanwhile is not None:
        meanwhile()


def _tensordict(items: dict, batch_size):
    from tensordict import TensorDict

    return TensorDict(items, batch_size=batch_size)


class _ByValue(pickle.Pickler):
    """A pickler that writes tensors as NumPy arrays and TensorDicts as their items: torch's own pickling of a
    tensor goes through its storage serialisation, which costs ~1.5 ms to write and ~2 ms to read one step's
    TensorDict (twenty times the arrays' cost), and ``Connection.send`` would pass tensors as shared memory,
    one file descriptor and socket round trip per tensor.  The values arrive bit for bit."""

    def reducer_override(self, obj):  # called for every object of a message but the builtins
        from tensordict import TensorDictBase  # lazily, as the trainer imports TorchRL (loaded before any message)

        if isinstance(obj, TensorDictBase):
            return _tensordict, (dict(obj.items()), tuple(obj.batch_size))
        if isinstance(obj, torch.Tensor) and obj.device.type == "cpu" and not obj.requires_grad \
                and obj.dtype != torch.bfloat16:  # NumPy has no bfloat16
            return torch.from_numpy, (obj.numpy(),)
        return NotImplemented


def _send(conn, msg) -> None:
    """``msg`` pickled by value (:class:`_ByValue`)."""
    buf = io.BytesIO()
    _ByValue(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(msg)
    conn.send_bytes(buf.getbuffer())


def _recv(conn):
    return pickle.loads(conn.recv_bytes())


class LocalEnvs:
    """The one env of the run, in this process (``env_workers = 0``)."""

    def __init__(self, env, raw_env, rng_of: Callable) -> None:
        self.env, self.raw_env, self.rng_of = env, raw_env, rng_of
        self.n = 1

    def reset_all(self, meanwhile: Callable | None = None) -> list[tuple[Any, list[str]]]:
        _run(meanwhile)
        return [reset_env(self.env)]

    def step(self, tds: dict[int, Any], meanwhile: Callable | None = None) -> dict[int, tuple[Any, dict]]:
        _run(meanwhile)
        return {k: step_env(self.env, self.raw_env, td) for k, td in tds.items()}

    def rng_states(self) -> list[dict]:
        return [self.rng_of(self.raw_env).bit_generator.state]

    def set_rng_states(self, states: list[dict]) -> None:
        self.rng_of(self.raw_env).bit_generator.state = states[0]

    def end_round(self) -> None:
        """Nothing to do between rounds for the in-process env."""

    def close(self) -> None:
        self.env.close()


def _serve(conn, build: Callable, seed: int, rng_of: Callable, num_threads: int) -> None:
    """A worker: build env ``build(seed)``, then answer the parent's commands until it says "close" or goes away."""
    import torch

    torch.set_num_threads(num_threads)
    env, raw_env = build(seed)
    try:
        while True:
            try:
                cmd, arg = _recv(conn)
            except EOFError:  # the training process ended (or was killed)
                return
            if cmd == "close":
                return
            try:
                if cmd == "reset":
                    out = reset_env(env)
                elif cmd == "step":
                    out = step_env(env, raw_env, arg)
                elif cmd == "rng":
                    out = rng_of(raw_env).bit_generator.state
                elif cmd == "set_rng":
                    rng_of(raw_env).bit_generator.state = arg
                    out = None
                else:
                    raise ValueError(f"unknown env worker command {cmd!r}")
                _send(conn, ("ok", out))
            except Exception as exc:  # noqa: BLE001 - the parent re-raises it
                _send(conn, ("error", f"{type(exc).__name__}: {exc}"))
    finally:
        env.close()


class WorkerEnvs:
    """K envs, each in a worker process (``env_workers = K``)."""

    def __init__(self, build: Callable, seed: int, n: int, rng_of: Callable, num_threads: int = 1) -> None:
        self.build, self.seed, self.n, self.rng_of, self.num_threads = build, seed, n, rng_of, num_threads
        self._ctx = mp.get_context("spawn")
        self._procs: list = []
        self._conns: list = []
        self._episodes = 0  # episodes each worker has run since it started
        self._start(None)

    def _start(self, states: list[dict] | None) -> None:
        for k in range(self.n):
            parent, child = self._ctx.Pipe()
            p = self._ctx.Process(target=_serve, args=(child, self.build, worker_seed(self.seed, k), self.rng_of,
                                                       self.num_threads), daemon=True)
            p.start()
            child.close()
            self._procs.append(p)
            self._conns.append(parent)
        if states is not None:
            self.set_rng_states(states)
        self._episodes = 0

    def _call(self, calls: dict[int, tuple[str, Any]], meanwhile: Callable | None = None) -> dict[int, Any]:
        """Send every worker its command first, run ``meanwhile()`` here, then collect the answers (so the workers
        and this process work at the same time)."""
        for k, msg in calls.items():
            try:
                _send(self._conns[k], msg)
            except (BrokenPipeError, ConnectionError):
                raise RuntimeError(f"env worker {k} (pid {self._procs[k].pid}) died "
                                   f"(exit code {self._procs[k].exitcode})") from None
        _run(meanwhile)
        out = {}
        for k in calls:
            try:
                status, value = _recv(self._conns[k])
            except (EOFError, ConnectionError):
                raise RuntimeError(f"env worker {k} (pid {self._procs[k].pid}) died "
                                   f"(exit code {self._procs[k].exitcode})") from None
            if status != "ok":
                raise RuntimeError(f"env worker {k}: {value}")
            out[k] = value
        return out

    def reset_all(self, meanwhile: Callable | None = None) -> list[tuple[Any, list[str]]]:
        self._episodes += 1
        out = self._call({k: ("reset", None) for k in range(self.n)}, meanwhile)
        return [out[k] for k in range(self.n)]

    def step(self, tds: dict[int, Any], meanwhile: Callable | None = None) -> dict[int, tuple[Any, dict]]:
        return self._call({k: ("step", td) for k, td in tds.items()}, meanwhile)

    def rng_states(self) -> list[dict]:
        out = self._call({k: ("rng", None) for k in range(self.n)})
        return [out[k] for k in range(self.n)]

    def set_rng_states(self, states: list[dict]) -> None:
        if len(states) != self.n:
            raise ValueError(f"{len(states)} env generator states for {self.n} env workers")
        self._call({k: ("set_rng", s) for k, s in enumerate(states)})

    def end_round(self) -> None:
        """Replace the workers by fresh processes once they have run RECYCLE_EPISODES episodes each."""
        if self._episodes >= RECYCLE_EPISODES:
            states = self.rng_states()
            self.close()
            self._start(states)

    def close(self) -> None:
        for conn in self._conns:
            try:
                _send(conn, ("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []


def make_envs(algo, cfg) -> LocalEnvs | WorkerEnvs:
    """The envs of a run: ``algo``'s own env in this process, or ``cfg.env_workers`` worker envs built by
    ``algo.build_env``."""
    if cfg.env_workers == 0:
        return LocalEnvs(algo.env, algo.raw_env, algo.rng_of)
    return WorkerEnvs(algo.build_env, cfg.seed, cfg.env_workers, algo.rng_of, cfg.num_threads)
