"""Prior data: recorded per-episode decisions as transitions that a learner samples beside its own.

An evaluation in the per-episode action mode (``TaskConfig(action_mode="episode")``, e.g. every variant of
``multifinger ceiling --split train``) records each decision of an episode (one per grasp attempt) as one
transition: the observation at the decision (in the ``full`` observation layout), the action, and the state
that Eq. 9 is computed from (:meth:`multifinger.task.PickPlaceTask.run_protocol`).  :func:`build_prior` turns such records into a
TorchRL-ready ``TensorDict`` — ``observation``, ``action`` and ``next`` (``observation``, ``reward``,
``tip_proximity`` (each finger's distance term of Eq. 9, for decomposed team rewards), ``done``, ``terminated``,
``truncated``) — with the reward a *given* training recipe would have paid:
Eq. 9 with that recipe's ``RewardConfig`` plus its ``success_bonus`` on success, the observation cut
to that recipe's layout (the ``feedback`` layout's last slots recomputed from the previous decision's record), and the action re-expressed in that recipe's per-episode action map (the same grasp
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
from multifinger.config import apply_overrides, config_diff
from multifinger.objects import load_split
from multifinger.reward import reward_terms
from multifinger.stats import read_records
from multifinger.task import (FEEDBACK_SLOTS, ObservationLayout, TaskConfig, attempt_feedback, decision_reward,
                              record_decisions, success_reward)

PRIOR_META = "prior.json"


def build_prior(record_files: Iterable[str | Path], task: TaskConfig):
    """The transitions of the per-episode records in ``record_files``, for training episodes of ``task``.

    ``task`` must use the per-episode action map and a training mode whose episode ends with the protocol's
    place (the reward of a recorded decision is what a ``place``-mode training episode pays: Eq. 9 after the
    lift of the episode's last attempt, plus ``success_bonus`` if it succeeded, :func:`decision_reward`).
    Records of several attempts per episode give one transition per attempt made, each leading to the next
    attempt's observation (an attempt that another follows pays 0), the last one ending the episode; they must
    have been made with the recipe's number of attempts.
    """
    from tensordict import TensorDict

    if task.action_mode != "episode":
        raise ValueError(f"prior data are one-decision episodes: the recipe needs action_mode='episode', "
                         f"not {task.action_mode!r}")
    train_ids = {e.object_id for e in load_split("train")}
    target, target_map = ObservationLayout.of(task), make_action_map(task)
    attempts = task.episode_action.attempts
    obs, nxt, act, rew, tips, last = [], [], [], [], [], []
    meta = {"files": [], "episodes": 0, "transitions": 0, "successes": 0, "outside_action_range": 0}
    slots: dict[str, tuple[list[int], list[str]]] = {}  # recorded layout -> (its slots of the recipe's layout, its names)
    for path in record_files:
        recs = read_records(path)
        if not recs:
            raise ValueError(f"{path} holds no episode records")
        meta["files"].append(str(path))
        recorded = _recorded_config(Path(path))
        if recorded is not None and recorded.scene != task.scene:  # other physics: not this recipe's experience
            raise ValueError(f"{path}: episodes recorded in another scene than the recipe's (recorded "
                             f"{config_diff(recorded.scene, task.scene)}, the recipe has "
                             f"{config_diff(task.scene, recorded.scene)}, scene.* settings)")
        recorded_map = None if recorded is None or _same_map(recorded, task) else make_action_map(recorded)
        for r in recs:
            if r["object_id"] not in train_ids:
                raise ValueError(f"{path}: object {r['object_id']} is not a train object (prior data come from the "
                                 f"train split only)")
            decisions = record_decisions(r)
            if not decisions:
                raise ValueError(f"{path}: episode of object {r['object_id']} has no transition (expected records of "
                                 f"the per-episode action mode)")
            made = recorded.episode_action.attempts if recorded is not None else (1 if "transition" in r else None)
            if (made is not None and made != attempts) or len(decisions) > attempts:
                raise ValueError(f"{path}: episodes recorded with {made or 'several'} grasp attempt(s) each; the recipe "
                                 f"makes {attempts} (episode_action.attempts)")
            steps = []
            for d in decisions:
                if d["layout"] not in slots:
                    slots[d["layout"]] = _layout_slots(d["layout"], target)
                o = np.asarray(d["observation"], np.float64)
                if len(o) != len(slots[d["layout"]][1]):
                    raise ValueError(f"a recorded {d['layout']!r} observation has {len(o)} values, expected "
                                     f"{len(slots[d['layout']][1])}")
                a = np.asarray(d["action"], np.float32)
                if recorded_map is not None:  # the same grasp parameters in the recipe's own action map
                    try:
                        a = target_map.to_action(*recorded_map.parameters(a))
                    except ValueError:  # a grasp that the recipe's map cannot express is not its data
                        break
                eq9 = reward_terms(np.asarray(d["tip_positions_m"]), np.asarray(d["object_centre_m"]),
                                   float(d["lift_height_m"]), task.reward)
                o = o[slots[d["layout"]][0]]
                if len(o) < target.dim:  # the feedback slots, from the previous decision's record (zeros at the first)
                    fb = np.zeros(len(FEEDBACK_SLOTS)) if not steps else attempt_feedback(
                        steps[-1][1], prev["lift_height_m"], prev["tip_positions_m"], prev["object_centre_m"])
                    o = np.concatenate([o, fb])
                steps.append((o, a, eq9))
                prev = d
            if len(steps) < len(decisions):  # one decision the recipe cannot express: the whole episode is left out
                meta["outside_action_range"] += 1
                continue
            for k, (o, a, eq9) in enumerate(steps):
                end = k == len(steps) - 1
                eq9 = decision_reward(eq9, ends_episode=end)
                obs.append(o)
                nxt.append(o if end else steps[k + 1][0])  # an episode's end: the next observation is never used
                act.append(a)
                rew.append(eq9.total + (success_reward(task, bool(r["success"])) if end else 0.0))
                tips.append(eq9.tip_proximity)
                last.append(end)
            meta["episodes"] += 1
            meta["successes"] += int(r["success"])
    n = len(obs)
    meta["transitions"] = n
    if n == 0:
        raise ValueError("no episode records given")
    done = torch.as_tensor(last, dtype=torch.bool)[:, None]
    td = TensorDict({"observation": torch.as_tensor(np.asarray(obs), dtype=torch.float32),
                     "action": torch.as_tensor(np.asarray(act), dtype=torch.float32),
                     "next": {"observation": torch.as_tensor(np.asarray(nxt), dtype=torch.float32),
                              "reward": torch.as_tensor(rew, dtype=torch.float32)[:, None],
                              "tip_proximity": torch.as_tensor(np.asarray(tips), dtype=torch.float32),
                              "done": done, "terminated": done.clone(), "truncated": torch.zeros_like(done)}},
                    batch_size=[n])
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


def _recorded_config(record_file: Path) -> TaskConfig | None:
    """The episode settings that ``record_file``'s episodes ran with (its evaluation's ``meta.json``), or ``None``
    when nothing is recorded."""
    meta = record_file.parent / "meta.json"
    if not meta.exists():
        return None
    return apply_overrides(TaskConfig(), json.loads(meta.read_text())["spec"].get("task_overrides", {}))


def _same_map(recorded: TaskConfig, task: TaskConfig) -> bool:
    """Whether a recorded action means the same grasp in ``task``'s per-episode action map (the scene, whose
    gripper sets the command range, is already the recipe's: :func:`build_prior` refuses another)."""
    return all(getattr(recorded, k) == getattr(task, k) for k in ("synergy", "episode_action"))


def _layout_slots(kind: str, target: ObservationLayout) -> tuple[list[int], list[str]]:
    """Where the ``target`` layout's slots sit in a recorded ``kind`` observation (by name), and ``kind``'s names."""
    src = ObservationLayout(target.n_segments, kind).names()
    where = {n: i for i, n in enumerate(src)}
    wanted = target.names()
    if target.kind == "feedback" and kind != "feedback":  # the feedback slots are recomputed from the records
        wanted = wanted[: -len(FEEDBACK_SLOTS)]
    missing = [n for n in wanted if n not in where]
    if missing:
        raise ValueError(f"recorded {kind!r} observations lack the slots {missing[:5]} of the recipe's layout")
    return [where[n] for n in wanted], src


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
