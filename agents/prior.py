"""Prior data: recorded one-decision episodes as transitions that a learner samples beside its own.

An evaluation in the per-episode action mode (``TaskConfig(action_mode="episode")``, e.g. every variant of
``multifinger ceiling --split train``) records each episode as one transition: the observation at the
decision (in the ``full`` observation layout), the action, and the state that Eq. 9 is computed from
(:meth:`multifinger.task.PickPlaceTask.run_protocol`).  :func:`build_prior` turns such records into a
TorchRL-ready ``TensorDict`` — ``observation``, ``action`` and ``next`` (``observation``, ``reward``,
``tip_proximity`` (each finger's distance term of Eq. 9, for decomposed team rewards), ``done``, ``terminated``,
``truncated``) — with the reward a *given* training recipe would have paid:
Eq. 9 with that recipe's ``RewardConfig`` plus its ``success_bonus`` on success, the observation cut
to that recipe's layout, and the action re-expressed in that recipe's per-episode action map (the same grasp
parameters; episodes whose grasp the recipe's map cannot express are left out and counted).  The dataset is saved as a memory-mapped TensorDict folder (:func:`save_prior`)
and read back with :func:`load_prior`.

Prior data must come from train objects only: :func:`build_prior` refuses records of test objects.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import numpy as np
import torch

from multifinger.actions import make_action_map
from multifinger.config import apply_overrides
from multifinger.objects import load_split
from multifinger.reward import reward_terms
from multifinger.stats import read_records
from multifinger.task import ObservationLayout, TaskConfig, success_reward

PRIOR_META = "prior.json"


def build_prior(record_files: Iterable[str | Path], task: TaskConfig):
    """The transitions of the per-episode records in ``record_files``, for training episodes of ``task``.

    ``task`` must use the per-episode action map and a training mode whose episode ends with the protocol's
    place (the reward of a recorded episode is Eq. 9 after the lift plus ``success_bonus`` on success, which
    is what a ``place``-mode training episode pays).
    """
    from tensordict import TensorDict

    if task.action_mode != "episode":
        raise ValueError(f"prior data are one-decision episodes: the recipe needs action_mode='episode', "
                         f"not {task.action_mode!r}")
    train_ids = {e.object_id for e in load_split("train")}
    target, target_map = ObservationLayout.of(task), make_action_map(task)
    obs, act, rew, tips = [], [], [], []
    meta = {"files": [], "episodes": 0, "successes": 0, "outside_action_range": 0}
    slots: dict[str, tuple[list[int], list[str]]] = {}  # recorded layout -> (its slots of the recipe's layout, its names)
    for path in record_files:
        recs = read_records(path)
        if not recs:
            raise ValueError(f"{path} holds no episode records")
        meta["files"].append(str(path))
        recorded_map = _recorded_map(Path(path), task)
        for r in recs:
            if r["object_id"] not in train_ids:
                raise ValueError(f"{path}: object {r['object_id']} is not a train object (prior data come from the "
                                 f"train split only)")
            tr = r.get("transition")
            if tr is None:
                raise ValueError(f"{path}: episode of object {r['object_id']} has no transition (expected records of "
                                 f"the per-episode action mode)")
            if tr["layout"] not in slots:
                slots[tr["layout"]] = _layout_slots(tr["layout"], target)
            o = np.asarray(tr["observation"], np.float64)
            if len(o) != len(slots[tr["layout"]][1]):
                raise ValueError(f"a recorded {tr['layout']!r} observation has {len(o)} values, expected "
                                 f"{len(slots[tr['layout']][1])}")
            a = np.asarray(tr["action"], np.float32)
            if recorded_map is not None:  # the same grasp parameters in the recipe's own action map
                try:
                    a = target_map.to_action(*recorded_map.parameters(a))
                except ValueError:  # a grasp that the recipe's map cannot express is not its data
                    meta["outside_action_range"] += 1
                    continue
            obs.append(o[slots[tr["layout"]][0]])
            act.append(a)
            eq9 = reward_terms(np.asarray(tr["tip_positions_m"]), np.asarray(tr["object_centre_m"]),
                               float(tr["lift_height_m"]), task.reward)
            rew.append(eq9.total + success_reward(task, bool(r["success"])))
            tips.append(eq9.tip_proximity)
            meta["successes"] += int(r["success"])
    n = len(obs)
    meta["episodes"] = n
    if n == 0:
        raise ValueError("no episode records given")
    o = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
    ones = torch.ones(n, 1, dtype=torch.bool)
    td = TensorDict({"observation": o, "action": torch.as_tensor(np.asarray(act), dtype=torch.float32),
                     "next": {"observation": o.clone(), "reward": torch.as_tensor(rew, dtype=torch.float32)[:, None],
                              "tip_proximity": torch.as_tensor(np.asarray(tips), dtype=torch.float32),
                              "done": ones, "terminated": ones.clone(), "truncated": ~ones}}, batch_size=[n])
    return td, meta


def prior_transitions(prior_data: str | Path, task: TaskConfig):
    """The prior transitions of a recipe's ``prior_data`` for its episodes ``task``: a dataset folder
    (:func:`save_prior`) or a folder of per-episode evaluations (e.g. a ``multifinger ceiling --split train``
    run), every ``episodes.jsonl`` below which is turned into transitions with ``task``'s reward
    (:func:`build_prior`)."""
    root = Path(prior_data)
    if (root / PRIOR_META).exists():
        return load_prior(root)
    files = sorted(root.rglob("episodes.jsonl"))
    if not files:
        raise FileNotFoundError(f"prior_data {root} holds neither a prior dataset nor episode records")
    return build_prior(files, task)[0]


def _recorded_map(record_file: Path, task: TaskConfig):
    """The per-episode action map that ``record_file``'s episodes acted in, when it differs from ``task``'s (its
    evaluation's ``meta.json`` names the episode settings); ``None`` when they are the same or nothing is recorded."""
    meta = record_file.parent / "meta.json"
    if not meta.exists():
        return None
    recorded = apply_overrides(TaskConfig(), json.loads(meta.read_text())["spec"].get("task_overrides", {}))
    same = all(getattr(recorded, k) == getattr(task, k) for k in ("synergy", "episode_action")) and \
        recorded.scene.gripper == task.scene.gripper
    return None if same else make_action_map(recorded)


def _layout_slots(kind: str, target: ObservationLayout) -> tuple[list[int], list[str]]:
    """Where the ``target`` layout's slots sit in a recorded ``kind`` observation (by name), and ``kind``'s names."""
    src = ObservationLayout(target.n_segments, kind).names()
    where = {n: i for i, n in enumerate(src)}
    missing = [n for n in target.names() if n not in where]
    if missing:
        raise ValueError(f"recorded {kind!r} observations lack the slots {missing[:5]} of the recipe's layout")
    return [where[n] for n in target.names()], src


def save_prior(td, meta: dict, out_dir: str | Path) -> Path:
    """Write the dataset as a memory-mapped TensorDict folder with ``prior.json`` beside it (which marks it complete)."""
    out = Path(out_dir)
    if (out / PRIOR_META).exists():
        raise ValueError(f"{out} already holds a prior dataset; choose another folder")
    td.memmap_(str(out / "data"))
    from multifinger.atomic import atomic_write_json

    atomic_write_json(out / PRIOR_META, meta)  # written last: a folder without it is an unfinished write
    return out


def load_prior(path: str | Path):
    """The dataset of :func:`save_prior` as an in-memory TensorDict."""
    from tensordict import TensorDict

    p = Path(path)
    if not (p / PRIOR_META).exists():
        raise FileNotFoundError(f"{p} holds no finished prior dataset (expected {p / PRIOR_META})")
    return TensorDict.load_memmap(str(p / "data")).to_tensordict()


def prior_meta(path: str | Path) -> dict:
    """The ``prior.json`` of a dataset folder."""
    return json.loads((Path(path) / PRIOR_META).read_text())
