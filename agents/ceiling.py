"""The grasp ceiling: the test protocol run with every variant of a documented grid of open-loop synergies.

Every variant (:mod:`agents.variants`) is one action of the per-episode action map, and every variant runs
the same protocol episodes (same objects, repetitions and seeds) with the evaluator, one resumable
evaluation folder per variant.  The summary gives

* the synergy (the baseline of Sec. V, ``a = 0``),
* the best single fixed variant,
* the ceiling: the share of episodes in which *some* variant succeeds — what a policy that picks the
  grasp parameters per episode could reach at most within this grid,

overall, with 95 % CIs bootstrapped over objects, and per object (``per_object.csv``).  With two or more
repetitions it also gives the **held-out per-object choice** (:func:`held_out_choice`): the success of always
taking, for each object, the variant that succeeded most often on that object's *other* repetitions.  The
ceiling counts an episode as won when any variant wins it, so it also counts luck: the same grasp on the
same object succeeds in some repetitions and fails in others.  The held-out choice is what knowing each
object's success rates (not the episode's luck) is worth.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
from pathlib import Path

import numpy as np

from agents.evaluation import EvalSpec, evaluate
from agents.variants import GRIDS, SYNERGY, Grid, GraspVariant
from multifinger.atomic import atomic_write_json, atomic_write_text
from multifinger.stats import (SuccessTable, bootstrap_ci, fmt_ci, fmt_diff, fmt_pct, paired_diff, read_records,
                               success_table)


# settings that every variant's episodes fix themselves: a --set of one of them (or inside one) is refused
VARIANT_SETTINGS = ("action_mode", "observation", "episode_action", "synergy")


def variant_spec(v: GraspVariant, split: str, repeats: int, limit: int | None, planner: str = "ggcnn",
                 map_overrides: dict | None = None, settings: dict | None = None) -> EvalSpec:
    """The evaluation of one variant: the protocol with the per-episode action map (with ``map_overrides``, its
    grid's :meth:`Grid.task_overrides`) and the episode ``settings`` (dotted keys of
    :class:`~multifinger.task.TaskConfig`, e.g. a scene setting; none of :data:`VARIANT_SETTINGS`).

    The records keep the decision's observation in the ``full`` layout (a superset of every layout, which does
    not change the episode), so a run on the train split serves as prior data for any observation setting.
    """
    for key in settings or {}:
        if key.split(".")[0] in VARIANT_SETTINGS:
            raise ValueError(f"--set {key}: the ceiling's variants set {key.split('.')[0]} themselves; the settings "
                             f"that may be changed are the others of the episode (e.g. scene.*)")
    kw = {k: val for k, val in dataclasses.asdict(v).items() if k != "name"}
    return EvalSpec(policy="grasp_variant", split=split, repeats=repeats, limit=limit, planner=planner,
                    policy_kwargs=kw, task_overrides={"action_mode": "episode", "observation": "full",
                                                      **(map_overrides or {}), **(settings or {})})


def add_variant_arguments(p, variant: str, split: str, repeats: int, limit: int | None) -> None:
    """The options of a probe that runs one variant of the grid on a split (defaults as given):
    ``--variant --split --repeats --limit --set``; :func:`variant_spec_from_arguments` reads them."""
    from agents.variants import DEFAULT_GRID
    from multifinger.cli import key_value

    p.add_argument("--variant", default=variant, choices=sorted(v.name for v in DEFAULT_GRID))
    p.add_argument("--split", default=split, choices=("train", "test"))
    p.add_argument("--repeats", type=int, default=repeats)
    p.add_argument("--limit", type=int, default=limit, help="first N objects of the split")
    p.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE", help="an episode setting, e.g. scene.*")


def variant_spec_from_arguments(p, a) -> tuple[EvalSpec, dict]:
    """The evaluation spec of :func:`add_variant_arguments`' options in ``a`` and those options as a dict; a bad
    value ends the command through ``p.error`` (one line, exit status 2)."""
    from agents.variants import DEFAULT_GRID
    from multifinger.cli import parse_key_values, task_config_from_overrides

    if a.repeats < 1 or (a.limit is not None and a.limit < 1):
        p.error(f"--repeats and --limit must be >= 1, got {a.repeats}, {a.limit}")
    settings = parse_key_values(a.set, "--set")
    try:
        task_config_from_overrides(settings)  # every value checked before anything runs
        spec = variant_spec({v.name: v for v in DEFAULT_GRID}[a.variant], a.split, a.repeats, a.limit,
                            settings=settings)
    except ValueError as exc:
        p.error(str(exc))
    return spec, {"variant": a.variant, "split": a.split, "repeats": a.repeats, "limit": a.limit, "settings": settings}


def run_ceiling(out_dir: str | Path, split: str = "test", repeats: int = 5, limit: int | None = None, workers: int = 1,
                grid: Grid = GRIDS["default"], progress: bool = True, variants: list[str] | None = None,
                settings: dict | None = None) -> dict:
    """Evaluate every variant into ``out_dir/variants/<name>`` (resumable), then write the summary files.

    ``settings``: episode settings of every variant (:func:`variant_spec`), e.g. a scene setting.

    ``variants``: evaluate only these (e.g. to extend a few variants to more repetitions); the summary files are
    then left as they are, and the return value is ``{"variants": {name: that variant's evaluation summary}}``.
    """
    names = [v.name for v in grid.variants]
    unknown = sorted(set(variants or ()) - set(names))
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}; the grid's variants are {names}")
    out = Path(out_dir)
    specs = {v.name: variant_spec(v, split, repeats, limit, map_overrides=grid.task_overrides(), settings=settings)
             for v in grid.variants if variants is None or v.name in variants}  # every setting checked first
    done = {name: evaluate(spec, out / "variants" / name, workers=workers, progress=progress)
            for name, spec in specs.items()}
    if variants is None:
        return summarise_ceiling(out, grid)
    return {"variants": done}


def summarise_ceiling(out_dir: str | Path, grid: Grid = GRIDS["default"]) -> dict:
    """summary.json, summary.md and per_object.csv of a finished ceiling run."""
    out = Path(out_dir)
    variants = grid.variants
    recs = {v.name: read_records(out / "variants" / v.name / "episodes.jsonl") for v in variants}
    tables = {n: success_table(r) for n, r in recs.items()}
    syn = tables[SYNERGY]
    for n, t in tables.items():
        if t.object_ids != syn.object_ids or t.columns != syn.columns or not np.array_equal(t.seeds, syn.seeds):
            raise ValueError(f"variant {n} did not run the synergy's episodes (expected the same objects, repeats and seeds)")
    stack = np.stack([tables[v.name].success for v in variants])  # variants × objects × repeats
    if np.isnan(stack).any():
        raise ValueError(f"{out} has unfinished variants: run the ceiling to the end first")
    rows = {}
    for v in variants:
        t = tables[v.name]
        rows[v.name] = {"describe": v.describe(), "mean_success": float(t.success.mean()),
                        "ci95": list(bootstrap_ci(t.success)),
                        "minus_synergy": None if v.name == SYNERGY else paired_diff(t, syn)}
    best = max((v.name for v in variants), key=lambda n: rows[n]["mean_success"])
    some = stack.max(axis=0)  # objects × repeats: did any variant succeed in this episode?
    ceiling = {"mean_success": float(some.mean()), "ci95": list(bootstrap_ci(some))}
    d = some.mean(axis=1) - stack[[v.name for v in variants].index(best)].mean(axis=1)
    summary = {"episodes_per_variant": int(some.size), "objects": len(syn.object_ids), "repeats": int(some.shape[1]),
               "synergy": rows[SYNERGY], "best_fixed": {"name": best, **rows[best]}, "ceiling": ceiling,
               "ceiling_minus_best_fixed": float(d.mean()), "variants": rows}
    if some.shape[1] >= 2:
        summary["held_out_choice"] = held_out_summary(stack, tables[best])
    atomic_write_json(out / "summary.json", summary)
    _write_per_object(out / "per_object.csv", syn.object_ids, variants, stack, best)
    atomic_write_text(out / "summary.md", _markdown(summary, variants))
    return summary


def held_out_choice(stack: np.ndarray, order: np.ndarray | None = None) -> np.ndarray:
    """Objects × repeats: the outcome, in each episode, of the variant with the most successes on the same object's
    other repetitions (leave one repetition out; ties go to the earliest variant of ``order``, by default the
    variants by falling overall success).  ``stack``: variants × objects × repeats of 0/1 outcomes, ≥ 2 repeats."""
    n_var, _, n_rep = stack.shape
    if n_rep < 2:
        raise ValueError(f"the held-out choice needs at least 2 repetitions, got {n_rep}")
    order = np.argsort(-stack.mean(axis=(1, 2)), kind="stable") if order is None else np.asarray(order)
    others = (stack.sum(axis=2, keepdims=True) - stack)[order]  # successes on the other repetitions, in tie order
    pick = order[np.argmax(others, axis=0)]  # objects × repeats: the chosen variant
    return np.take_along_axis(stack, pick[None], axis=0)[0]


def independent_tries(outcomes: np.ndarray, tries: int = 2) -> np.ndarray:
    """Per object, the success of ``tries`` attempts of the same grasp if they were independent repetitions: the
    mean, over every set of ``tries`` distinct repetitions of the object, of whether any of them succeeded
    (unbiased for 1 − (1 − p)^tries, p the object's success rate).  ``outcomes``: objects × repeats of 0/1.

    It says what re-grasping after a failed attempt could be worth if a retry were another draw of the
    episode's luck (the object put back, the grasp replanned); a real retry starts from wherever the failure
    left the object."""
    n_rep = outcomes.shape[1]
    if not 1 <= tries <= n_rep:
        raise ValueError(f"tries must be between 1 and the {n_rep} repetitions, got {tries}")
    sets = list(itertools.combinations(range(n_rep), tries))
    return np.mean([outcomes[:, list(c)].max(axis=1) for c in sets], axis=0)


def held_out_summary(stack: np.ndarray, best: SuccessTable) -> dict:
    """The held-out choice of ``stack`` (:func:`held_out_choice`): its success with a 95 % CI over objects and its
    paired difference from ``best``, the best single variant's table of the same episodes."""
    chosen = held_out_choice(stack)
    return {"mean_success": float(chosen.mean()), "ci95": list(bootstrap_ci(chosen)),
            "minus_best_fixed": paired_diff(dataclasses.replace(best, success=chosen), best)}


def _write_per_object(path: Path, object_ids, grid, stack: np.ndarray, best: str) -> None:
    from multifinger.objects import get_entry

    names = [v.name for v in grid]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["object_id", "smallest_extent_m", "synergy", "best_fixed", "ceiling"] + names)
    for i, oid in enumerate(object_ids):
        per = stack[:, i, :]  # variants × repeats
        w.writerow([oid, round(min(get_entry(oid).extents_m), 4), per[names.index(SYNERGY)].mean(),
                    per[names.index(best)].mean(), per.max(axis=0).mean()] + [float(x) for x in per.mean(axis=1)])
    atomic_write_text(path, buf.getvalue())


def _markdown(s: dict, grid) -> str:
    lines = [f"Grasp ceiling: {s['objects']} objects × {s['repeats']} repetitions, the same episodes for every variant.",
             "", "| variant | settings | success % | 95 % CI | − synergy (paired 95 % CI) |", "|---|---|---|---|---|"]
    for v in grid:
        r = s["variants"][v.name]
        lines.append(f"| {v.name} | {r['describe']} | {fmt_pct(r['mean_success'])} | {fmt_ci(r['ci95'])} | "
                     f"{fmt_diff(r['minus_synergy'])} |")
    c = s["ceiling"]
    lines += ["", f"- synergy: {fmt_pct(s['synergy']['mean_success'])} % {fmt_ci(s['synergy']['ci95'])}",
              f"- best fixed variant: {s['best_fixed']['name']}, {fmt_pct(s['best_fixed']['mean_success'])} % "
              f"{fmt_ci(s['best_fixed']['ci95'])}",
              f"- ceiling (some variant succeeds): {fmt_pct(c['mean_success'])} % {fmt_ci(c['ci95'])}, "
              f"{100 * s['ceiling_minus_best_fixed']:+.1f} points over the best fixed variant"]
    if "held_out_choice" in s:
        h = s["held_out_choice"]
        lines.append(f"- held-out per-object choice (the variant that won most often on the object's other "
                     f"repetitions): {fmt_pct(h['mean_success'])} % {fmt_ci(h['ci95'])}, "
                     f"{fmt_diff(h['minus_best_fixed'])} points over the best fixed variant")
    lines.append("")
    return "\n".join(lines)
