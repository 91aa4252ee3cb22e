"""``multifinger report``: one comparison report of evaluations, training runs and grasp ceilings.

What it reads (each PATH is one of these or a folder searched for them, at any depth):

* an **evaluation** folder (``meta.json`` + ``episodes.jsonl``, written by :mod:`agents.evaluation`);
* a **training run** folder (``config.json`` + ``train.csv``, written by ``multifinger train``);
* a **grasp ceiling** folder (``summary.json`` + ``variants/*/``, written by ``multifinger ceiling``).

Evaluations are grouped into rows by what was evaluated: the policy, its arguments, the episode settings and
the protocol (split, objects, repetitions, base seed, planner) — and, for a learned policy, the recipe it was
trained with (the training run's ``config.json`` without its seed, found through the run's
``summary.json``; without a training run, the checkpoint's path with its seed left out).  The seeds of one
recipe are pooled (:func:`multifinger.stats.pool_seeds`).  A ceiling adds a row whose episodes succeed when
any of its variants succeeded (:func:`multifinger.stats.best_of`), drawn as a reference line.

What it writes into ``--out``: ``index.html`` (one page, its pictures beside it in ``figures/``, nothing
fetched from the network), ``report.md`` (the same for a repository page), ``table.json`` (the comparison
table) and ``figures/*.png``.  Every number comes from :mod:`multifinger.stats`: success with a 95 %
bootstrap CI over objects; the paired difference from the reference row with its CI, over the episodes
both rows ran (same object, repetition and seed); the interquartile mean and the probability of
improvement of Agarwal et al. (2021) over a runs × objects score matrix.  Per split, success and the grasp
parameters that per-episode policies chose (mapped through each evaluation's own action map) are shown by
tercile of the objects' smallest extent (flat / middle / thick).

Episode pictures: for each row (``--media-for`` chooses rows, ``--no-media`` none), one successful and one
failed episode are replayed with the evaluator's code (:mod:`agents.media`) and shown as keyframe strips.
"""

from __future__ import annotations

import argparse
import functools
import html
import json
import math
import os
import re
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from multifinger import stats
from multifinger.atomic import atomic_write, atomic_write_json, atomic_write_text
from multifinger.cli import output_folder, positive_int
from multifinger.config import scene_settings

SKIP_FOLDERS = {"__pycache__", "node_modules", "tb", "figures"}
_SEED = re.compile(r"(^|[_-])seed\d+(?=$|[_-])")
_ROLE = re.compile(r"^(eval|train)(_|$)")
KINDS = ("scripted", "learned", "ceiling")
KIND_COLOURS = {"scripted": "#4c72b0", "learned": "#dd8452", "ceiling": "#55a868"}


# ------------------------------------------------------------------ what is found on disk
@dataclass
class Evaluation:
    """One evaluation folder."""

    folder: Path
    spec: dict
    records: list[dict]
    label: str  # where it is, relative to the searched PATH, seed and role words left out
    where: str  # its path relative to the searched PATH's parent
    commit: str | None = None  # the code's git commit when it was (last) run; older evaluations did not record it


@dataclass
class TrainRun:
    """One training run folder."""

    folder: Path
    config: dict
    summary: dict
    label: str
    where: str

    @property
    def seed(self):
        return self.config.get("seed", self.summary.get("seed"))


@dataclass
class CeilingRun:
    """One ``multifinger ceiling`` folder."""

    folder: Path
    label: str
    where: str


@dataclass
class Row:
    """One line of the comparison: an evaluation, the pooled seeds of a recipe, or a ceiling."""

    name: str
    kind: str
    policy: str
    config: str
    spec: dict
    runs: list[list[dict]]
    seeds: list
    evals: list[Evaluation | None]
    trains: list[TrainRun | None]
    sort_key: str
    notes: list[str] = field(default_factory=list)

    @property
    def records(self) -> list[dict]:
        return [r for rs in self.runs for r in rs]

    @property
    def table(self) -> stats.SuccessTable:
        return stats.pool_seeds(self.runs)

    @property
    def split(self) -> str:
        return self.spec.get("split", "?")


def _label(parts: tuple[str, ...]) -> str:
    """A row name from a folder's path: ``eval_``/``train_`` and ``seed<N>`` left out (``variants`` too)."""
    out = []
    for p in parts:
        if p == "variants":
            continue
        q = _ROLE.sub("", _SEED.sub("", p)).strip("_-")
        if q:
            out.append(q)
    return "/".join(out) or "/".join(parts)


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds {type(data).__name__}, expected a JSON object")
    return data


def discover(paths) -> tuple[list[Evaluation], list[TrainRun], list[CeilingRun]]:
    """Every evaluation, training run and ceiling folder under ``paths`` (each found once, sorted by path)."""
    evals, trains, ceilings, seen = [], [], [], set()
    for root in map(Path, paths):
        if not root.is_dir():
            raise ValueError(f"{str(root)!r} is not a folder (expected an evaluation folder, a training run folder "
                             "or a folder holding them)")
        top = root.resolve()
        base = top.parent if _is_result_folder(top) else top
        for dirpath, dirnames, filenames in os.walk(top):
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_FOLDERS and not d.startswith("."))
            d = Path(dirpath)
            if d in seen:
                continue
            seen.add(d)
            names = set(filenames)
            rel = d.relative_to(base).parts or (d.name,)
            label, where = _label(rel), "/".join(rel)
            if {"meta.json", "episodes.jsonl"} <= names:
                meta = _read_json(d / "meta.json")
                if not isinstance(meta.get("spec"), dict) or "policy" not in meta["spec"]:
                    raise ValueError(f"{d / 'meta.json'} has no evaluation spec (expected the 'spec' an evaluation writes)")
                evals.append(Evaluation(d, meta["spec"], stats.read_records(d / "episodes.jsonl"), label, where,
                                        meta.get("code_commit")))
            if {"config.json", "train.csv"} <= names:
                summary = _read_json(d / "summary.json") if "summary.json" in names else {}
                trains.append(TrainRun(d, _read_json(d / "config.json"), summary, label, where))
            if "summary.json" in names and (d / "variants").is_dir():
                ceilings.append(CeilingRun(d, label, where))
    return evals, trains, ceilings


def _is_result_folder(d: Path) -> bool:
    return ((d / "meta.json").is_file() and (d / "episodes.jsonl").is_file()) or \
        ((d / "config.json").is_file() and (d / "train.csv").is_file()) or \
        ((d / "summary.json").is_file() and (d / "variants").is_dir())


# ------------------------------------------------------------------ rows
def _canon(value) -> str:
    return json.dumps(value, sort_keys=True, default=str)


_ABSENT = object()


@functools.cache
def _shared_defaults() -> dict:
    """The defaults of the settings every run has, as a saved config holds them: :class:`agents.common.TrainConfig`'s
    and its whole ``task`` tree."""
    import dataclasses

    from agents.common import TrainConfig
    from multifinger.config import to_plain
    from multifinger.task import TaskConfig

    top = {f.name: to_plain(f.default) for f in dataclasses.fields(TrainConfig) if f.default is not dataclasses.MISSING}
    return {**top, "task": to_plain(TaskConfig())}


def _drop_defaults(value, default):
    """``value`` without the settings (at any depth) that are ``None`` or equal to ``default``'s at the same place:
    a setting added to the code later, unset or at a default that keeps the old behaviour, leaves the recipe of a
    run saved before it as it was."""
    if not isinstance(value, dict):
        return value
    default = default if isinstance(default, dict) else {}
    return {k: _drop_defaults(v, default.get(k, _ABSENT)) for k, v in value.items()
            if v is not None and v != default.get(k, _ABSENT)}


def _recipe(config: dict) -> dict:
    """A training run's settings without what differs between the seeds of one recipe (:func:`_drop_defaults`)."""
    return _drop_defaults({k: v for k, v in config.items() if k not in ("seed", "progress")}, _shared_defaults())


def _protocol(spec: dict) -> str:
    """``test × 5``, ``test, first 40 objects × 1``, ..."""
    text = spec.get("split", "?")
    if spec.get("limit"):
        text += f", first {spec['limit']} objects"
    text += f" × {spec.get('repeats', '?')}"
    if spec.get("planner", "ggcnn") != "ggcnn":
        text += f", {spec['planner']} planner"
    if spec.get("base_seed", 0):
        text += f", base seed {spec['base_seed']}"
    return text


def _settings_text(spec: dict) -> str:
    kwargs = {k: v for k, v in spec.get("policy_kwargs", {}).items() if k != "checkpoint" and v is not None}
    parts = []
    if kwargs:
        parts.append("policy " + ", ".join(f"{k}={v}" for k, v in sorted(kwargs.items())))
    if spec.get("task_overrides"):
        parts.append("settings " + ", ".join(f"{k}={v}" for k, v in sorted(spec["task_overrides"].items())))
    return "; ".join(parts) or "defaults"


def _seedless(path: str) -> str:
    return re.sub(r"seed\d+", "seed*", path)


def _from_runs(path: str) -> str | None:
    """``path`` from its last ``runs`` folder on (``runs/sac/seed0``), or None: how a run folder is named
    whatever the machine or working directory it was written from (a summary may hold it relative, an
    evaluation's spec absolute)."""
    parts = Path(path).parts
    if "runs" not in parts:
        return None
    i = len(parts) - 1 - parts[::-1].index("runs")
    return "/".join(parts[i:])


def _checkpoint_text(checkpoint: str) -> str:
    """A row's config when its checkpoint's training run is not among the records: the checkpoint, seeds as
    ``seed*``, from its ``runs`` folder on (no machine's absolute path)."""
    return "checkpoint " + _seedless(_from_runs(checkpoint) or checkpoint)


def build_rows(evals: list[Evaluation], trains: list[TrainRun], ceilings: list[CeilingRun]) -> tuple[list[Row], list[str]]:
    """Group the evaluations into rows and add one row per ceiling; returns ``(rows, notes)``."""
    notes: list[str] = []
    by_checkpoint: dict[str, TrainRun] = {}
    by_run_name: dict[str, list[TrainRun]] = {}  # from the ``runs`` folder on (:func:`_from_runs`)
    for t in trains:
        final = t.summary.get("final_checkpoint")
        for key in ([os.path.normpath(str(Path(final).parent))] if final else []) + [str(t.folder)]:
            by_checkpoint.setdefault(key, t)
        name = _from_runs(str(Path(final).parent)) if final else None
        if name:
            by_run_name.setdefault(name, []).append(t)

    def train_of(checkpoint: str) -> TrainRun | None:
        parent = Path(checkpoint).parent
        for key in (os.path.normpath(str(parent)), str(parent.resolve())):
            if key in by_checkpoint:
                return by_checkpoint[key]
        # the same run folder written from elsewhere, if it names one run (copies of one run hold one summary)
        named = by_run_name.get(_from_runs(str(parent)) or "", [])
        return named[0] if len({_canon(t.summary) for t in named}) == 1 else None

    groups: dict[tuple, list[tuple[Evaluation, TrainRun | None]]] = {}
    for ev in evals:
        if not ev.records:
            notes.append(f"{ev.where}: no episode records yet, left out")
            continue
        spec = ev.spec
        protocol = tuple(spec.get(k) for k in ("split", "repeats", "limit", "base_seed", "planner"))
        kwargs = {k: v for k, v in spec.get("policy_kwargs", {}).items() if k != "checkpoint"}
        checkpoint = spec.get("policy_kwargs", {}).get("checkpoint")
        common = (spec["policy"], _canon(kwargs), _canon(spec.get("task_overrides", {})), protocol)
        if checkpoint is None:
            groups.setdefault(("scripted",) + common, []).append((ev, None))
        else:
            t = train_of(str(checkpoint))
            recipe = _canon(_recipe(t.config)) if t else _checkpoint_text(str(checkpoint))
            groups.setdefault(("learned",) + common + (recipe,), []).append((ev, t))

    rows: list[Row] = []
    for key, members in groups.items():
        kind = key[0]
        # one row per set of seeds; an evaluation whose seed a row has already goes to the next row, unless its
        # records are that evaluation's (a copy, left out)
        sets: list[dict] = []
        for i, (ev, t) in enumerate(members):
            s = None if kind == "scripted" else (t.seed if t else _seed_in(str(ev.spec["policy_kwargs"]["checkpoint"])))
            slot = s if (s is not None or kind == "scripted") else f"#{i}"
            copy = next((m for st in sets if slot in st for m in [st[slot]] if m[0].records == ev.records), None)
            if copy is not None:
                notes.append(f"{ev.where}: the same episode records as {copy[0].where}, left out")
                continue
            target = next((st for st in sets if slot not in st), None)
            if target is None:
                target = {}
                sets.append(target)
            target[slot] = (ev, t)
        for st in sets:
            order = sorted(st, key=lambda k: (k is None or isinstance(k, str), k if isinstance(k, int) else 0, str(k)))
            chosen = [st[k] for k in order]
            seeds = [] if kind == "scripted" else [k if isinstance(k, int) else None for k in order]
            rows.append(_row(kind, chosen, seeds))
    by_folder = {ev.folder: ev for ev in evals}
    for c in ceilings:
        variants = sorted(p for p in (c.folder / "variants").iterdir() if (p / "episodes.jsonl").is_file())
        sets = [(by_folder[p.resolve()].records if p.resolve() in by_folder else stats.read_records(p / "episodes.jsonl"))
                for p in variants]
        recs = stats.best_of([s for s in sets if s])
        if not recs:
            notes.append(f"{c.where}: no episode that every variant ran, no ceiling row")
            continue
        spec = by_folder[variants[0].resolve()].spec if variants[0].resolve() in by_folder else \
            _read_json(variants[0] / "meta.json")["spec"]
        rows.append(Row(name=(c.label + "/ceiling") if c.label else "ceiling", kind="ceiling",
                        policy=f"best of {len(variants)} variants",
                        config=f"{c.where}/variants: " + ", ".join(p.name for p in variants), spec=spec, runs=[recs],
                        seeds=[], evals=[None], trains=[None], sort_key=str(c.folder / "variants" / "~")))
    rows.sort(key=lambda r: r.sort_key)
    seen: Counter = Counter()
    for r in rows:  # unique names
        seen[r.name] += 1
        if seen[r.name] > 1:
            r.name = f"{r.name} ({_protocol(r.spec)})" if seen[r.name] == 2 else f"{r.name} [{seen[r.name]}]"
    return rows, notes


def _row(kind: str, chosen: list[tuple[Evaluation, TrainRun | None]], seeds: list) -> Row:
    """The row of the evaluations ``chosen`` (one per seed)."""
    first = chosen[0][0]
    ts = [t for _, t in chosen if t is not None]
    if kind == "scripted":
        config = _settings_text(first.spec)
    elif ts:
        where = _seedless(ts[0].where) + "/config.json"
        extra = _settings_text(first.spec)
        config = f"recipe {where}" + ("" if extra == "defaults" else f"; {extra}")
    else:
        config = _checkpoint_text(str(first.spec["policy_kwargs"]["checkpoint"]))
    return Row(name=first.label, kind=kind, policy=first.spec["policy"], config=config, spec=first.spec,
               runs=[ev.records for ev, _ in chosen], seeds=seeds, evals=[ev for ev, _ in chosen],
               trains=[t for _, t in chosen], sort_key=str(first.folder))


def _seed_in(path: str):
    found = re.findall(r"seed(\d+)", path)
    return int(found[-1]) if found else None


def find_row(rows: list[Row], name: str, what: str = "--reference") -> Row:
    """The row called ``name``, or the only row whose name's last part is ``name``."""
    exact = [r for r in rows if r.name == name]
    if exact:
        return exact[0]
    tail = [r for r in rows if r.name.rsplit("/", 1)[-1] == name]
    if len(tail) == 1:
        return tail[0]
    names = ", ".join(r.name for r in rows)
    if tail:
        raise ValueError(f"{what} {name!r} matches several rows ({', '.join(r.name for r in tail)}); "
                         f"expected one of the full names: {names}")
    raise ValueError(f"{what} {name!r} is no row of this report; expected one of: {names}")


# ------------------------------------------------------------------ the table
def _r(x, nd: int = 6):
    if x is None:
        return None
    if isinstance(x, (list, tuple)):
        return [_r(v, nd) for v in x]
    x = float(x)
    return None if not math.isfinite(x) else round(x, nd)


def _is_synergy(spec: dict) -> bool:
    """Whether an evaluation runs the paper's synergy with one attempt: the baseline policy with its own settings, or
    the grasp variant whose every parameter is the synergy's."""
    kwargs, overrides = spec.get("policy_kwargs") or {}, spec.get("task_overrides") or {}
    if overrides.get("episode_action.attempts", 1) != 1:
        return False
    if spec.get("policy") == "baseline":
        return not kwargs
    return spec.get("policy") == "grasp_variant" and all(v in (None, 0) for v in kwargs.values())


def scene_synergy(rows: list[Row], row: Row, ref: Row | None) -> Row | None:
    """The synergy of ``row``'s scene when that scene is not the reference's: among the synergy's rows with the same
    scene settings, the one sharing the most episodes with ``row`` (None if none shares any)."""
    scene = scene_settings(row.spec.get("task_overrides"))
    if ref is None or scene == scene_settings(ref.spec.get("task_overrides")) or _is_synergy(row.spec):
        return None
    best, shared = None, 0
    for cand in rows:
        if cand is row or not _is_synergy(cand.spec) or scene_settings(cand.spec.get("task_overrides")) != scene:
            continue
        n = sum(map(len, stats.shared_episodes(row.runs, cand.runs)[0]))
        if n > shared:
            best, shared = cand, n
    return best


def _paired(row: Row, other: Row, what: str = ""):
    """``row`` − ``other`` on the episodes both ran: None when they share none, else (the two pooled tables of those
    episodes, how many episodes are paired, ``{"mean", "ci95"}`` of the paired difference — None where its CI cannot
    be computed, which is noted on the row as "no paired difference``what``")."""
    a, b = stats.shared_episodes(row.runs, other.runs)
    if not (a and b):
        return None
    ta, tb = stats.pool_seeds(a), stats.pool_seeds(b)
    try:
        m, lo, hi = stats.paired_diff_ci(ta, tb)
    except ValueError as exc:
        row.notes.append(f"no paired difference{what}: {exc}")
        return ta, tb, sum(map(len, a)), None
    return ta, tb, sum(map(len, a)), {"mean": _r(m), "ci95": _r([lo, hi])}


def row_entry(row: Row, ref: Row | None, synergy: Row | None = None) -> dict:
    """One row of ``table.json`` (the statistics of :mod:`multifinger.stats`); ``synergy`` is the synergy of the
    row's own scene where that is not the reference's (:func:`scene_synergy`)."""
    table = row.table
    recs = row.records
    scores = stats.run_object_scores(table)
    ci = stats.table_ci(table)
    out = {"name": row.name, "kind": row.kind, "policy": row.policy, "config": row.config, "seeds": row.seeds,
           "episodes": len(recs), "objects": len(table.object_ids), "success": _r(stats.mean_success(recs)),
           "ci95": _r(list(ci)) if ci else None, "diff_vs_reference": None, "paired_episodes": None,
           "split": row.split, "protocol": _protocol(row.spec),
           "iqm": {"value": _r(stats.interquartile_mean(scores)), "ci95": _r(list(stats.interquartile_mean_ci(scores)))},
           "probability_of_improvement": None,
           "objects_solved": int(sum(any(r["success"] for r in rs) for rs in stats.by_object(recs).values())),
           "failure_reasons": stats.failure_counts(recs),
           "commits": sorted({e.commit for e in row.evals if e is not None and e.commit})}
    if row.kind == "learned":
        per = []
        for s, rs in zip(row.seeds, row.runs):
            c = stats.table_ci(stats.success_table(rs))
            per.append({"seed": s, "episodes": len(rs), "success": _r(stats.mean_success(rs)),
                        "ci95": _r(list(c)) if c else None})
        out["per_seed"] = per
        if len(per) > 1:
            out["seed_mean_sd"] = _r(list(stats.seed_spread([p["success"] for p in per])))
    if ref is not None and row is not ref:
        paired = _paired(row, ref)
        if paired is None:
            out["paired_episodes"] = 0
        elif paired[3] is not None:
            ta, tb, out["paired_episodes"], out["diff_vs_reference"] = paired
            x, y = stats.run_object_scores(ta), stats.run_object_scores(tb)
            out["probability_of_improvement"] = {"value": _r(stats.probability_of_improvement(x, y)),
                                                 "ci95": _r(list(stats.probability_of_improvement_ci(x, y)))}
    if synergy is not None:
        paired = _paired(row, synergy, f" with {synergy.name}")
        out["diff_vs_scene_synergy"] = (None if paired is None or paired[3] is None
                                        else {"synergy": synergy.name, **paired[3], "paired_episodes": paired[2]})
    return out


# ------------------------------------------------------------------ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, written: list[Path], dpi: int = 90) -> Path:
    """Write ``fig`` as a PNG of at most 256 colours (a third of the bytes, the same look for line art)."""
    import io

    from PIL import Image

    plt = _plt()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.1)
    finally:
        plt.close(fig)
    buf.seek(0)
    image = Image.open(buf).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    atomic_write(path, lambda fh: image.save(fh, format="PNG", optimize=True), binary=True)
    written.append(path)
    return path


def figure_success(rows: list[Row], entries: list[dict], ref: Row | None, path: Path, written: list) -> Path:
    """Success of every row with its 95 % CI (the paper's Fig. 6, one bar per policy); ceilings also as lines."""
    plt = _plt()
    n = len(rows)
    fig, ax = plt.subplots(figsize=(12, 0.3 * n + 1.4))
    y = np.arange(n)[::-1]
    for yi, row, e in zip(y, rows, entries):
        m = e["success"] or 0.0
        lo, hi = e["ci95"] or (m, m)
        ax.barh(yi, 100 * m, color=KIND_COLOURS[row.kind], edgecolor="black" if row is ref else "none",
                linewidth=1.5 if row is ref else 0, height=0.7)
        ax.errorbar(100 * m, yi, xerr=[[100 * (m - lo)], [100 * (hi - m)]], color="black", capsize=2, lw=0.8)
        ax.text(100 * hi + 0.8, yi, f"{100 * m:.1f}", va="center", fontsize=7)
    for row, e in zip(rows, entries):
        if row.kind == "ceiling":
            ax.axvline(100 * e["success"], color=KIND_COLOURS["ceiling"], ls="--", lw=1.2)
            ax.text(100 * e["success"], n - 0.4, f"ceiling {100 * e['success']:.0f} % ({row.split} split) ",
                    color=KIND_COLOURS["ceiling"], fontsize=7, va="bottom", ha="right")
    ax.set_yticks(y)
    ax.set_yticklabels([f"{r.name}  [{_protocol(r.spec)}]" + ("  (reference)" if r is ref else "") for r in rows],
                       fontsize=7)
    ax.set_xlabel("success, % of episodes (95 % CI, bootstrap over objects)")
    ax.set_xlim(0, 100)
    ax.set_ylim(-0.7, n + 0.2)
    handles = [plt.Rectangle((0, 0), 1, 1, color=KIND_COLOURS[k]) for k in KINDS if any(r.kind == k for r in rows)]
    ax.legend(handles, [k for k in KINDS if any(r.kind == k for r in rows)], fontsize=7, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path, written)


@functools.lru_cache(maxsize=None)
def _smallest_extent(object_id: int) -> float:
    """The object's smallest extent (m); NaN for an id in no split."""
    from multifinger.objects import get_entry

    try:
        return float(min(get_entry(object_id).extents_m))
    except ValueError:
        return float("nan")


def per_object_success(row: Row) -> dict[int, float]:
    """Object → mean success over every episode of the row."""
    return {o: stats.mean_success(rs) for o, rs in stats.by_object(row.records).items()}


def figure_heatmap(rows: list[Row], split: str, path: Path, written: list) -> Path:
    """Success per object (columns, ordered by the object's smallest extent) of every row (lines) of one split."""
    plt = _plt()
    per = [per_object_success(r) for r in rows]
    objects = sorted({o for p in per for o in p}, key=lambda o: (_smallest_extent(o), o))
    m = np.array([[p.get(o, np.nan) for o in objects] for p in per])
    fig, ax = plt.subplots(figsize=(max(6.0, 0.11 * len(objects) + 3.5), 0.3 * len(rows) + 1.6))
    cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")
    im = ax.imshow(np.ma.masked_invalid(m), aspect="auto", cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([r.name for r in rows], fontsize=7)
    ax.set_xticks(range(len(objects)))
    ax.set_xticklabels([str(o) for o in objects], fontsize=5, rotation=90)
    ax.set_xlabel(f"{split} objects, ordered by their smallest extent (flat → thick); grey: not run")
    fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01, label="success")
    fig.tight_layout()
    return _save(fig, path, written)


REASON_COLOURS = {"success": "#55a868", "not_lifted": "#c44e52", "dropped_before_target": "#dd8452",
                  "outside_target": "#8172b3", "stuck_to_gripper": "#937860", "not_on_table": "#da8bc3",
                  "physics_error": "#333333"}


def figure_failures(rows: list[Row], path: Path, written: list) -> Path:
    """The share of each episode outcome (success and the failure reasons) per row."""
    plt = _plt()
    counts = [stats.failure_counts(r.records) for r in rows]
    total = Counter()
    for c in counts:
        total.update(c)
    reasons = ["success"] + sorted((k for k in total if k != "success"), key=lambda k: -total[k])
    fig, ax = plt.subplots(figsize=(12, 0.3 * len(rows) + 1.6))
    y = np.arange(len(rows))[::-1]
    left = np.zeros(len(rows))
    extra = iter(plt.get_cmap("tab10").colors)
    for reason in reasons:
        share = np.array([c.get(reason, 0) / max(sum(c.values()), 1) for c in counts])
        ax.barh(y, 100 * share, left=100 * left, height=0.7, label=reason.replace("_", " "),
                color=REASON_COLOURS.get(reason) or next(extra))
        left += share
    ax.set_yticks(y)
    ax.set_yticklabels([r.name for r in rows], fontsize=7)
    ax.set_xlim(0, 100)
    ax.set_xlabel("% of episodes")
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.legend(fontsize=7, ncol=min(len(reasons), 4), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    return _save(fig, path, written)


CURVE_PANELS = (  # (title, candidate columns of train.csv, first found is drawn)
    ("episode reward", ("episode_reward",)),
    ("training success", ("success", "lifted")),
    ("policy entropy −log π", ("entropy", "entropy_wrist")),
    ("entropy coefficient α", ("alpha", "alpha_wrist")),
)


def figure_curves(title: str, runs: list[TrainRun], window: int, path: Path, written: list) -> Path | None:
    """Training curves of one recipe: mean over its seeds with a 95 % t-band (the paper's Fig. 5)."""
    plt = _plt()
    cols = [stats.read_columns(t.folder / "train.csv") for t in runs]
    cols = [c for c in cols if "step" in c and np.isfinite(c["step"]).any()]
    if not cols:
        return None
    lo, hi = min(np.nanmin(c["step"]) for c in cols), max(np.nanmax(c["step"]) for c in cols)
    grid = np.linspace(lo, hi, 200)
    fig, axes = plt.subplots(1, len(CURVE_PANELS), figsize=(3.3 * len(CURVE_PANELS), 2.7))
    for ax, (name, keys) in zip(axes, CURVE_PANELS):
        key = next((k for k in keys if all(k in c and np.isfinite(c[k]).any() for c in cols)), None)
        if key is None:
            ax.set_title(f"{name}: not logged", fontsize=8)
            ax.axis("off")
            continue
        mean, low, high = stats.curve_ci(cols, key, window, grid)
        if key in ("success", "lifted"):  # shares of episodes
            low, high = np.clip(low, 0, 1), np.clip(high, 0, 1)
        ax.plot(grid, mean, color="C0", lw=1.3)
        if len(cols) > 1:
            ax.fill_between(grid, low, high, color="C0", alpha=0.25, lw=0)
        ax.set_title(f"{name} ({key})" if key != keys[0] else name, fontsize=8)
        ax.set_xlabel("env steps", fontsize=7)
        ax.xaxis.set_major_locator(plt.MaxNLocator(4))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    band = f"mean of {len(cols)} seeds, 95 % t-band" if len(cols) > 1 else "1 seed"
    fig.suptitle(f"{title}: {band}; {window}-episode moving average", fontsize=9)
    fig.tight_layout()
    return _save(fig, path, written)


# ------------------------------------------------------------------ flatness terciles
def extent_terciles(rows: list[Row]) -> list[tuple[str, Callable[[float], bool]]]:
    """``(name, test of a smallest extent in m)`` of the flat, middle and thick objects of ``rows`` (one split's):
    split at the terciles of their objects' smallest extents; ``[]`` when fewer than 3 extents are known."""
    objects = {o for r in rows for o in stats.by_object(r.records)}
    known = [v for v in map(_smallest_extent, objects) if np.isfinite(v)]
    if len(known) < 3:
        return []
    e1, e2 = np.quantile(known, [1 / 3, 2 / 3])
    return [(f"flat (< {100 * e1:.1f} cm)", lambda v: v < e1), ("middle", lambda v: e1 <= v < e2),
            (f"thick (≥ {100 * e2:.1f} cm)", lambda v: v >= e2)]


def _in_class(object_id: int, test: Callable[[float], bool]) -> bool:
    """Whether the object's smallest extent passes a tercile's test (an unknown extent passes none)."""
    v = _smallest_extent(int(object_id))
    return bool(np.isfinite(v) and test(v))


def tercile_table(rows: list[Row]) -> tuple[list[str], list[list[str]]]:
    """Success and the main failure per tercile of the objects' smallest extent (one split's rows)."""
    bins = extent_terciles(rows)
    if not bins:
        return [], []
    objects = sorted({o for r in rows for o in stats.by_object(r.records)})
    header = ["policy"] + [f"{name}, {sum(1 for o in objects if _in_class(o, test))} objects" for name, test in bins]
    body = []
    for r in rows:
        cells = [r.name]
        for _, test in bins:
            rs = [x for x in r.records if _in_class(x["object_id"], test)]
            if not rs:
                cells.append("—")
                continue
            fails = Counter(stats.failure_reason(x) for x in rs if not x["success"])
            main = fails.most_common(1)[0][0].replace("_", " ") if fails else "none"
            cells.append(f"{100 * stats.mean_success(rs):.1f} % · {main}")
        body.append(cells)
    return header, body


# ------------------------------------------------------------------ grasp parameters by object class
# (column, physical value → the shown unit, decimals) of the 7 parameters of a per-episode decision
GRASP_PARAMETERS = (("yaw offset (deg)", np.degrees, 1), ("palm reach (cm)", lambda v: 100 * v, 2),
                    ("closing time (s)", np.asarray, 2)) + tuple((f"f{i} (rad)", np.asarray, 3) for i in range(4))
FINGER_ORDER = ("f0 and f2 close towards each other along the best grasp's closing axis (at yaw offset 0), "
                "f1 and f3 across it")


def _episode_action_map(ev: Evaluation):
    """The per-episode action map of the episode settings that ``ev`` ran with (its meta.json's task overrides)."""
    from agents.evaluation import spec_task_config
    from multifinger.actions import make_action_map

    task = spec_task_config(ev.spec)
    if task.action_mode != "episode":
        raise ValueError(f"{ev.folder / 'episodes.jsonl'} records per-episode decisions, but the task_overrides in "
                         f"{ev.folder / 'meta.json'} give action_mode {task.action_mode!r}, not 'episode'")
    return make_action_map(task)


def run_decisions(ev: Evaluation, records: list[dict]) -> list[tuple[int, np.ndarray]]:
    """``(object id, grasp parameters)`` of the episodes of one run that record their decisions (the first attempt's
    with several): yaw offset (rad), palm reach (m), closing time (s) and the four finger commands (rad), from the
    action map of ``ev``'s settings."""
    from multifinger.task import record_decisions

    decided = [(r, d[0]) for r in records if (d := record_decisions(r))]
    if not decided:
        return []
    amap = _episode_action_map(ev)
    out = []
    for r, first in decided:
        try:
            a = amap.validate(first.get("action"))
        except ValueError as exc:
            raise ValueError(f"{ev.folder / 'episodes.jsonl'}: the episode of object {r['object_id']}, repetition "
                             f"{r.get('repeat')}: {exc}") from None
        yaw, reach, close_time, commands = amap.parameters(a)
        out.append((int(r["object_id"]), np.array([yaw, reach, close_time, *commands])))
    return out


def row_decisions(row: Row) -> list[tuple[int, np.ndarray]]:
    """:func:`run_decisions` of every run of ``row`` that is one evaluation (each with its own settings); a
    ceiling's best-of episodes come from several variants and have none."""
    return [d for ev, rs in zip(row.evals, row.runs) if ev is not None for d in run_decisions(ev, rs)]


def _mean_sd(values: np.ndarray, decimals: int) -> str:
    """``"mean ± sd"`` (sample sd, 0 for one value), or "—" for no values."""
    if len(values) == 0:
        return "—"
    m, s = stats.seed_spread(values)
    return f"{m:.{decimals}f} ± {s:.{decimals}f}"


def _parameter_cells(policy: str, class_name: str, chosen: list[tuple[int, np.ndarray]]) -> list[str]:
    """One line of :func:`grasp_parameter_table`: the decisions ``chosen`` of one row on one class of objects."""
    values = np.array([p for _, p in chosen]).reshape(len(chosen), len(GRASP_PARAMETERS))
    counts = f"{_count(len({o for o, _ in chosen}), 'object')}, {_count(len(chosen), 'episode')}"
    return [policy, f"{class_name}, {counts}"] + [_mean_sd(unit(values[:, i]), nd)
                                                 for i, (_, unit, nd) in enumerate(GRASP_PARAMETERS)]


def grasp_parameter_table(rows: list[Row]) -> tuple[list[str], list[list[str]]]:
    """Mean ± sd of each chosen grasp parameter per tercile of the objects' smallest extent (one split's rows, the
    terciles of :func:`tercile_table`): a line per tercile of each row whose episodes record their decisions."""
    bins = extent_terciles(rows)
    body = []
    for r in rows if bins else []:
        decisions = row_decisions(r)
        if decisions:
            body += [_parameter_cells(r.name, name, [(o, p) for o, p in decisions if _in_class(o, test)])
                     for name, test in bins]
    if not body:
        return [], []
    return ["policy", "class"] + [name for name, _, _ in GRASP_PARAMETERS], body


# ------------------------------------------------------------------ episodes
def pick_episodes(row: Row) -> list[tuple[str, int, dict]]:
    """``(what, run index, record)``: the row's first success and its first episode of its most common failure."""
    out = []
    ordered = [(i, r) for i, rs in enumerate(row.runs) for r in sorted(rs, key=lambda r: (r["object_id"], r["repeat"]))]
    ok = next(((i, r) for i, r in ordered if r["success"]), None)
    if ok:
        out.append(("success", *ok))
    fails = Counter(stats.failure_reason(r) for _, r in ordered if not r["success"])
    if fails:
        reason = fails.most_common(1)[0][0]
        i, r = next((i, r) for i, r in ordered if not r["success"] and stats.failure_reason(r) == reason)
        out.append(("failure", i, r))
    return out


def _checkpoint(row: Row, i: int) -> str | None:
    """An existing file for the learned policy of run ``i``: the evaluation's checkpoint, or its training run's."""
    ck = row.evals[i].spec.get("policy_kwargs", {}).get("checkpoint")
    cands = [Path(ck), Path.cwd() / ck]
    t = row.trains[i]
    if t is not None:
        cands += [t.folder / "final.pt", t.folder / "actor.pt"]
    return next((str(c) for c in cands if c.is_file()), None)


def episode_media(row: Row, slug: str, figures: Path, written: list) -> list[dict]:
    """Replay the row's chosen episodes and write their keyframe strips; one dict per episode (or its problem)."""
    from agents.evaluation import EvalSpec
    from agents.media import describe, replay, write_strip

    out = []
    if row.kind == "ceiling":
        return out
    for what, i, rec in pick_episodes(row):
        ev = row.evals[i]
        spec_dict = dict(ev.spec)
        item = {"what": what, "object_id": rec["object_id"], "repeat": rec["repeat"], "seed": rec["seed"],
                "recorded": describe(rec), "image": None, "note": ""}
        if "checkpoint" in spec_dict.get("policy_kwargs", {}):
            ck = _checkpoint(row, i)
            if ck is None:
                item["note"] = (f"not replayed: checkpoint {spec_dict['policy_kwargs']['checkpoint']} not found "
                                "(neither is the training run's final.pt or actor.pt)")
                out.append(item)
                continue
            spec_dict["policy_kwargs"] = {**spec_dict["policy_kwargs"], "checkpoint": ck}
        try:
            ep = replay(EvalSpec(**spec_dict), int(rec["object_id"]), int(rec["seed"]), repeat=int(rec["repeat"]))
        except Exception as exc:  # noqa: BLE001 - a picture that cannot be made is named on the page, not fatal
            item["note"] = f"not replayed: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
            out.append(item)
            continue
        now = describe(ep.record)
        seed_txt = f", training seed {row.seeds[i]}" if row.kind == "learned" and row.seeds[i] is not None else ""
        title = f"{row.name} · object {rec['object_id']}, repetition {rec['repeat']}{seed_txt} · {now}"
        path = figures / f"episode_{slug}_{what}.png"
        write_strip(ep, path, title, n=6, frame_width_in=2.2, dpi=90)
        written.append(path)
        item["image"] = f"figures/{path.name}"
        if (bool(ep.record["success"]), ep.record["reason"]) != (bool(rec["success"]), rec["reason"]):
            item["note"] = (f"replayed with this code: {now}; the evaluation recorded {item['recorded']} "
                            "(it was run with earlier code)")
        out.append(item)
    return out


# ------------------------------------------------------------------ pages
def _diff(d) -> str:
    """A table.json difference ``{"mean", "ci95"}`` as :func:`multifinger.stats.fmt_diff` prints one."""
    return stats.fmt_diff(d and {"mean": d["mean"], "ci_lo": d["ci95"][0], "ci_hi": d["ci95"][1]})

def _prob(p) -> str:
    return "—" if not p else f"{p['value']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]"


TABLE_HEADER = ["row", "kind", "policy", "protocol", "seeds", "episodes", "objects", "success %", "95 % CI",
                "− reference, points (paired 95 % CI)", "paired episodes", "IQM % [95 % CI]",
                "P(better than reference) [95 % CI]", "config", "commit"]


def table_cells(e: dict, ref_name: str | None) -> list[str]:
    name = e["name"] + (" (reference)" if e["name"] == ref_name else "")
    seeds = str(len(e["seeds"])) if e["seeds"] else "—"
    succ = stats.fmt_pct(e["success"])
    if e.get("seed_mean_sd"):
        succ += f" (seeds {stats.fmt_pct(e['seed_mean_sd'][0])} ± {stats.fmt_pct(e['seed_mean_sd'][1])})"
    iqm = f"{stats.fmt_pct(e['iqm']['value'])} {stats.fmt_ci(e['iqm']['ci95'])}"
    paired = "—" if e["paired_episodes"] is None else str(e["paired_episodes"])
    return [name, e["kind"], e["policy"], e["protocol"], seeds, str(e["episodes"]), str(e["objects"]), succ,
            stats.fmt_ci(e["ci95"]),
            _diff(e["diff_vs_reference"]), paired, iqm, _prob(e["probability_of_improvement"]), e["config"],
            ", ".join(e["commits"]) or "—"]


def markdown_table(header: list[str], body: list[list[str]]) -> str:
    esc = [[str(c).replace("|", "\\|") for c in row] for row in body]
    return "\n".join([stats.md_row(header), "|" + "---|" * len(header)] + [stats.md_row(r) for r in esc])


def html_table(header: list[str], body: list[list[str]], cls: str, ident: str | None = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in body)
    idattr = f' id="{ident}"' if ident else ""
    return f'<table class="{cls}"{idattr}><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>'


_CSS = """body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:1400px;padding:0 1em;
color:#222;line-height:1.45}table{border-collapse:collapse;font-size:13px;margin:1em 0}th,td{border:1px solid #ccc;
padding:3px 6px;text-align:left;vertical-align:top}th{background:#f3f3f3}
table.comparison td:not(:first-child):not(:last-child){white-space:nowrap}tr:nth-child(even) td{background:#fafafa}
img{max-width:100%;height:auto;border:1px solid #eee;margin:.3em 0}figure{margin:1em 0}figcaption{font-size:13px;
color:#555}code{background:#f3f3f3;padding:0 3px}.note{color:#7a4b00}"""

STATS_TEXT = (
    "Success: the share of successful episodes; its 95 % CI is a percentile bootstrap over objects (10,000 "
    "resamples; each object's episodes resampled together), over the objects that have all their episodes. "
    "A learned recipe's seeds are pooled: each seed's evaluation adds its repetitions as columns of one "
    "object × episode table. The difference from the reference is paired: only the episodes both rows ran "
    "(same object, repetition and episode seed) count, and the objects are resampled jointly for both. "
    "IQM: the interquartile mean of Agarwal et al. (2021), the mean of the middle 50 % of the runs × objects "
    "scores (a run is a training seed, a score is a run's success on an object over its repetitions). "
    "P(better than reference): their probability of improvement, the chance that a run of the row scores "
    "higher on an object than a run of the reference (ties half), averaged over the paired objects. Both are "
    "computed by multifinger.stats (numpy, the estimators of the rliable library) with bootstrap CIs over "
    "objects. A row of another scene than the reference's (other scene.* settings) also has, in table.json, "
    "its paired difference from the synergy of its own scene (diff_vs_scene_synergy).")


def _shown(path) -> str:
    """``path`` relative to the working folder when it is inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve())) or "."
    except ValueError:
        return str(path)


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def _fig_block_md(src: str, caption: str) -> str:
    return f"![{caption}]({src})\n\n*{caption}*\n"


def _fig_block_html(src: str, caption: str) -> str:
    return (f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _slugs(rows: list[Row]) -> dict[str, str]:
    out, used = {}, set()
    for r in rows:
        s = re.sub(r"[^A-Za-z0-9._-]+", "-", r.name).strip("-").lower() or "row"
        base, k = s, 2
        while s in used:
            s, k = f"{base}-{k}", k + 1
        used.add(s)
        out[r.name] = s
    return out


def build_report(paths, out_dir, reference: str | None = None, table_path=None, media: bool = True,
                 media_for: list[str] | None = None, window: int = 10, title: str = "Comparison report",
                 progress: bool = True) -> dict:
    """Read ``paths``, write the report into ``out_dir`` (and ``table_path``); returns the ``table.json`` object."""
    t0 = time.perf_counter()
    if window < 1:
        raise ValueError(f"window must be >= 1 episode, got {window}")
    if media_for and not media:
        raise ValueError("--media-for chooses the rows whose episodes are shown, and --no-media shows none: give one")
    evals, trains, ceilings = discover(paths)
    if not evals and not trains:
        raise ValueError(f"no evaluation (meta.json + episodes.jsonl) and no training run (config.json + train.csv) "
                         f"under {', '.join(map(str, paths))}")
    rows, notes = build_rows(evals, trains, ceilings)
    ref = find_row(rows, reference) if reference is not None else None
    if ref is not None:  # the reference first, then the rows of its protocol, then the others (each by folder)
        rows.sort(key=lambda r: (r is not ref, _protocol(r.spec) != _protocol(ref.spec), r.sort_key))
    chosen = {find_row(rows, n, "--media-for").name for n in media_for} if media_for else None
    out = Path(out_dir)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    entries = [row_entry(r, ref, scene_synergy(rows, r, ref)) for r in rows]
    table = {"reference": ref.name if ref else None, "rows": entries}
    slugs = _slugs(rows)

    md: list[str] = [f"# {title}", ""]
    hb: list[str] = [f"<h1>{html.escape(title)}</h1>"]
    srcs = ", ".join(f"`{_shown(p)}`" for p in paths)
    intro = (f"{len(rows)} rows from {_count(len(evals), 'evaluation folder')}, {_count(len(trains), 'training run')} "
             f"and {_count(len(ceilings), 'grasp ceiling')} under {srcs}. Reference: "
             + (f"**{ref.name}** ({_protocol(ref.spec)})." if ref else "none (no paired differences)."))
    md += [intro, ""]
    hb.append(f"<p>{html.escape(intro.replace('**', '').replace('`', ''))}</p>")

    # comparison table
    body = [table_cells(e, table["reference"]) for e in entries]
    md += ["## Comparison", "", markdown_table(TABLE_HEADER, body), "", STATS_TEXT, ""]
    hb += ["<h2>Comparison</h2>", html_table(TABLE_HEADER, body, "comparison", "comparison"),
           f"<p>{html.escape(STATS_TEXT)}</p>"]
    if rows:
        figure_success(rows, entries, ref, figures / "success.png", written)
        cap = "Success of every row with its 95 % CI (bootstrap over objects); dashed: a ceiling."
        md += ["## Success", "", _fig_block_md("figures/success.png", cap)]
        hb += ["<h2>Success</h2>", _fig_block_html("figures/success.png", cap)]

    # training curves
    curves: list[tuple[str, str]] = []
    matched = set()
    for r in rows:
        ts = [t for t in r.trains if t is not None]
        matched.update(t.folder for t in ts)
        if ts:
            p = figure_curves(r.name, ts, window, figures / f"curves_{slugs[r.name]}.png", written)
            if p:
                curves.append((f"figures/{p.name}", f"Training of {r.name} ({r.config})."))
    alone: dict[str, list[TrainRun]] = {}
    for t in trains:
        if t.folder not in matched:
            alone.setdefault(_canon(_recipe(t.config)), []).append(t)
    for ts in alone.values():
        name = ts[0].label
        p = figure_curves(name, ts, window, figures / f"curves_train_{re.sub(r'[^A-Za-z0-9._-]+', '-', name).strip('-').lower()}.png", written)
        if p:
            curves.append((f"figures/{p.name}", f"Training of {name} (no evaluation found)."))
    if curves:
        md += ["## Training curves", ""]
        hb += ["<h2>Training curves</h2>"]
        for src, cap in curves:
            md.append(_fig_block_md(src, cap))
            hb.append(_fig_block_html(src, cap))

    # per object and failure reasons
    splits = sorted({r.split for r in rows}, key=lambda s: (s != "test", s))
    if rows:
        md += ["## Success per object", ""]
        hb += ["<h2>Success per object</h2>"]
    for split in splits:
        srows = [r for r in rows if r.split == split]
        p = figure_heatmap(srows, split, figures / f"objects_{split}.png", written)
        cap = f"Success per {split} object (columns) of every row on the {split} split."
        md.append(_fig_block_md(f"figures/{p.name}", cap))
        hb.append(_fig_block_html(f"figures/{p.name}", cap))
        head, tb = tercile_table(srows)
        if tb:
            txt = f"Success and the most common failure by the {split} objects' smallest extent (terciles):"
            md += [txt, "", markdown_table(head, tb), ""]
            hb += [f"<p>{html.escape(txt)}</p>", html_table(head, tb, "terciles")]
        head, tb = grasp_parameter_table(srows)
        if tb:
            txt = (f"Grasp parameters by object class: mean ± sd over the {split} episodes of each row that decides "
                   f"once per episode, by the same terciles of the smallest extent; {FINGER_ORDER}.")
            md += [txt, "", markdown_table(head, tb), ""]
            hb += [f"<p>{html.escape(txt)}</p>", html_table(head, tb, "grasp-parameters")]
    frows = [r for r in rows if r.kind != "ceiling"]
    if frows:
        p = figure_failures(frows, figures / "failures.png", written)
        reasons = sorted({k for r in frows for k in stats.failure_counts(r.records)}, key=lambda k: (k != "success", k))
        head = ["policy", "episodes"] + [k.replace("_", " ") for k in reasons]
        tb = [[r.name, str(len(r.records))] + [str(stats.failure_counts(r.records).get(k, 0)) for k in reasons]
              for r in frows]
        cap = "Outcome of the episodes of every row: success or the failure reason."
        md += ["## Failure reasons", "", _fig_block_md(f"figures/{p.name}", cap), markdown_table(head, tb), ""]
        hb += ["<h2>Failure reasons</h2>", _fig_block_html(f"figures/{p.name}", cap), html_table(head, tb, "reasons")]

    # episodes
    shown = [r for r in rows if media and r.kind != "ceiling" and (chosen is None or r.name in chosen)]
    if shown:
        md += ["## Episodes", "", "One successful episode and one of the most common failure of each row, replayed "
               "with the evaluator's code (`multifinger episode`); frames from a camera beside the table.", ""]
        hb += ["<h2>Episodes</h2>", "<p>One successful episode and one of the most common failure of each row, "
               "replayed with the evaluator's code (<code>multifinger episode</code>); frames from a camera beside "
               "the table.</p>"]
        for r in shown:
            if progress:
                print(f"[report] episodes of {r.name}", flush=True)
            items = episode_media(r, slugs[r.name], figures, written)
            md += [f"### {r.name}", ""]
            hb.append(f"<h3>{html.escape(r.name)}</h3>")
            for it in items:
                cap = (f"{it['what']}: object {it['object_id']}, repetition {it['repeat']}, seed {it['seed']} "
                       f"(recorded: {it['recorded']})")
                if it["image"]:
                    md.append(_fig_block_md(it["image"], cap))
                    hb.append(_fig_block_html(it["image"], cap))
                if it["note"]:
                    md += [f"> {cap}: {it['note']}", ""]
                    hb.append(f'<p class="note">{html.escape(cap)}: {html.escape(it["note"])}</p>')
            if not items:
                md += ["No episodes to show.", ""]
                hb.append("<p>No episodes to show.</p>")

    notes = notes + [f"{r.name}: {n}" for r in rows for n in r.notes]
    if notes:
        md += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
        hb += ["<h2>Notes</h2>", "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>"]

    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(hb) + "\n</body></html>\n")
    atomic_write_json(out / "table.json", table)
    if table_path is not None:
        atomic_write_json(table_path, table)
    atomic_write_text(out / "report.md", "\n".join(md).rstrip() + "\n")
    atomic_write_text(out / "index.html", page)
    keep = {p.resolve() for p in written}
    for old in figures.glob("*"):  # pictures of an earlier report that this one does not show
        if old.suffix in (".png", ".gif") and old.resolve() not in keep:
            old.unlink()
    if progress:
        print(f"[report] {len(rows)} rows, {len(written)} figures → {out / 'index.html'} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
    return table


# ------------------------------------------------------------------ multifinger report
def existing_folder(text: str) -> str:
    """An existing folder."""
    if not Path(text).is_dir():
        what = "a file" if Path(text).exists() else "missing"
        raise argparse.ArgumentTypeError(f"{text!r} is {what}, expected an existing folder (an evaluation, a "
                                         "training run, or a folder holding them)")
    return text


def json_file(text: str) -> str:
    """A file ending in .json that is not a folder."""
    p = Path(text)
    if p.suffix != ".json" or p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is {'a folder' if p.is_dir() else 'no .json file'}, expected a "
                                         "file name ending in .json")
    if p.parent.exists() and not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: {str(p.parent)!r} is a file, expected a folder")
    return text


def _report(args: argparse.Namespace) -> None:
    table = build_report(args.paths, args.out, reference=args.reference, table_path=args.table,
                         media=not args.no_media, media_for=args.media_for, window=args.window)
    ref = table["reference"]
    for e in table["rows"]:
        print(f"{e['name']:<48} {e['protocol']:<28} success {stats.fmt_pct(e['success']):>5} % "
              f"{stats.fmt_ci(e['ci95']):<14}"
              + (f"  − {ref}: {_diff(e['diff_vs_reference'])}" if e["diff_vs_reference"] else ""))


def register(sub) -> None:
    """Add ``report`` to the ``multifinger`` parser."""
    r = sub.add_parser("report", help="one comparison report (HTML, markdown, JSON) of evaluations and training runs",
                       description="Reads evaluation folders, training run folders and grasp ceilings (each PATH one "
                                   "of them or a folder searched for them), groups the evaluations by what was "
                                   "evaluated (seeds of a recipe pooled) and writes OUT/index.html, OUT/report.md, "
                                   "OUT/table.json and OUT/figures/ (pictures an earlier report left there and this "
                                   "one does not show are removed).")
    r.add_argument("paths", nargs="+", type=existing_folder, metavar="PATH",
                   help="an evaluation folder, a training run folder, or a folder holding them (searched at any depth)")
    r.add_argument("--reference", default=None, metavar="NAME",
                   help="the row the others are compared with, by name or its last part, e.g. baseline "
                        "(unset: no paired differences)")
    r.add_argument("--out", type=output_folder, required=True, help="report folder (index.html, report.md, table.json, figures/)")
    r.add_argument("--table", type=json_file, default=None,
                   help="also write the comparison table to this .json file (unset: only OUT/table.json)")
    r.add_argument("--no-media", action="store_true", help="replay no episodes (no keyframe strips)")
    r.add_argument("--media-for", action="append", default=None, metavar="NAME",
                   help="a row whose success and failure episodes are replayed and shown (repeatable; unset: every row)")
    r.add_argument("--window", type=positive_int, default=10, help="episodes in the moving average of training curves")
    r.set_defaults(func=_report)
