"""Statistics of protocol episodes and training curves (numpy; scipy for a t quantile).

An *episode record* is one JSON object a line of an evaluation's ``episodes.jsonl`` with at least
``object_id``, ``repeat``, ``seed``, ``success`` and ``reason`` (see ``agents.evaluation``).

Confidence intervals follow the paper's protocol (Sec. V: every test object run ``repeats`` times):

* :func:`bootstrap_ci` — percentile bootstrap of the mean success over *objects*: each object's episodes
  are resampled together (10,000 resamples, seeded), because the objects are the main source of variance;
* :func:`paired_diff_ci` — the same for the difference between two policies run on the same
  (object, repeat, seed) episodes: objects are resampled jointly for both, so what the objects share
  cancels;
* :func:`wilson_ci` — the Wilson score interval over all episodes, reported beside the bootstrap.

Several seeds of a learned recipe are pooled with :func:`pool_seeds`: each seed's evaluation adds its
repetitions as further columns of one object × episode table.

Aggregate estimators of Agarwal et al. 2021 (implemented here on numpy): :func:`interquartile_mean` and
:func:`probability_of_improvement` over a runs × objects score matrix (:func:`run_object_scores`), with
bootstrap intervals over objects.  Paired comparisons use only the episodes both sides hold
(:func:`shared_episodes`); :func:`best_of` gives the ceiling of a grid of variants run on the same episodes.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

Z95 = 1.959963984540054  # two-sided 95 % standard-normal quantile
N_BOOT = 10_000


# ------------------------------------------------------------------ records
def read_records(path: str | os.PathLike) -> list[dict]:
    """The episode records of one JSONL file, in file order; ``[]`` when the file does not exist.

    Blank lines and a line cut by a crash (not valid JSON) are skipped: that episode is simply run again
    by a resumed evaluation.  When an episode (``object_id``, ``repeat``) appears twice, the first record
    is kept.  A line that is valid JSON but not an episode record raises ``ValueError`` naming the line.
    """
    path = Path(path)
    if not path.exists():
        return []
    out, seen = [], set()
    with open(path) as fh:
        for number, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(rec, dict) or "object_id" not in rec or "repeat" not in rec:
                raise ValueError(f"{path}:{number} is not an episode record (expected a JSON object with "
                                 f"'object_id' and 'repeat'), got {line[:80]!r}")
            key = (rec["object_id"], rec["repeat"])
            if key not in seen:
                seen.add(key)
                out.append(rec)
    return out


def read_columns(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The numeric columns of a CSV log (e.g. a training run's ``train.csv``) as float arrays; blank cells → NaN,
    ``True``/``False`` → 1.0/0.0.

    Columns holding other text are left out.
    """
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path} has no data rows (expected a CSV log with a header and one row per entry)")
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([_cell(r[k]) for r in rows])
        except ValueError:
            continue
    return out


def _cell(text: str | None) -> float:
    """One CSV cell as a number: blank → NaN, ``True``/``False`` → 1.0/0.0 (e.g. a ``success`` column)."""
    if text in ("", None):
        return np.nan
    if text in ("True", "False"):
        return float(text == "True")
    return float(text)


def by_object(records: Sequence[dict]) -> dict[int, list[dict]]:
    """Object id → its records, in record order (ids ascending)."""
    out: dict[int, list[dict]] = {}
    for r in sorted(records, key=lambda r: int(r["object_id"])):
        out.setdefault(int(r["object_id"]), []).append(r)
    return out


def failure_reason(record: dict) -> str:
    """The reason's name: its text before the first ``:`` (``"physics_divergence: ..."`` → ``"physics_divergence"``)."""
    return record["reason"].split(":")[0]


def failure_counts(records: Sequence[dict]) -> dict[str, int]:
    """Episodes per reason name (:func:`failure_reason`; ``"success"`` included), names sorted."""
    out: dict[str, int] = {}
    for r in records:
        key = failure_reason(r)
        out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items()))


def mean_success(records: Sequence[dict]) -> float:
    """Fraction of successful episodes (NaN for no episodes)."""
    return sum(bool(r["success"]) for r in records) / len(records) if records else float("nan")


# ------------------------------------------------------------------ the object × episode table
@dataclass(frozen=True)
class SuccessTable:
    """Success (1.0 / 0.0) of episodes: one row per object, one column per (run, repeat).

    ``seeds`` holds each episode's seed, ``-1`` where ``success`` is NaN (the episode is missing).  A table
    of one evaluation has run 0 only; :func:`pool_seeds` adds one run per seed of a recipe.
    """

    object_ids: tuple[int, ...]
    columns: tuple[tuple[int, int], ...]  # (run, repeat)
    success: np.ndarray  # objects × columns, NaN = missing
    seeds: np.ndarray  # objects × columns, int64, -1 = missing

    def complete(self) -> np.ndarray:
        """The rows (objects) that have every episode."""
        return self.success[~np.isnan(self.success).any(axis=1)]

    def repeat_success(self) -> dict[int, float]:
        """Repeat → mean success over the objects that have it (columns of the same repeat pooled over runs)."""
        reps = sorted({rep for _, rep in self.columns})
        return {rep: float(np.nanmean(self.success[:, [j for j, (_, r) in enumerate(self.columns) if r == rep]]))
                for rep in reps}


def success_table(records: Sequence[dict]) -> SuccessTable:
    """The object × repeat table of one evaluation's records."""
    return pool_seeds([records])


def pool_seeds(runs: Sequence[Sequence[dict]]) -> SuccessTable:
    """One table of several evaluations of a recipe (one per training seed): run ``i``'s repeats become columns ``(i, repeat)``."""
    ids = sorted({int(r["object_id"]) for rs in runs for r in rs})
    cols = sorted({(i, int(r["repeat"])) for i, rs in enumerate(runs) for r in rs})
    row, col = {o: k for k, o in enumerate(ids)}, {c: k for k, c in enumerate(cols)}
    success = np.full((len(ids), len(cols)), np.nan)
    seeds = np.full((len(ids), len(cols)), -1, dtype=np.int64)
    for i, rs in enumerate(runs):
        for r in rs:
            at = row[int(r["object_id"])], col[(i, int(r["repeat"]))]
            success[at] = float(r["success"])
            seeds[at] = int(r["seed"])
    return SuccessTable(tuple(ids), tuple(cols), success, seeds)


# ------------------------------------------------------------------ intervals
def _percentile_bootstrap(per_object: np.ndarray, n_boot: int, seed: int, level: float) -> tuple[float, float]:
    """Percentile interval of the mean of ``per_object`` (one value per object), objects resampled."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(per_object), size=(n_boot, len(per_object)))
    boot = per_object[idx].mean(axis=1)
    lo, hi = np.quantile(boot, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def bootstrap_ci(per_object: np.ndarray, n_boot: int = N_BOOT, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean success, resampling objects (rows of ``per_object``, e.g. :meth:`SuccessTable.complete`).

    Fewer than two objects: the interval is the mean itself (NaN for none).
    """
    per_object = np.asarray(per_object, float)
    if per_object.shape[0] < 2:
        m = float(per_object.mean()) if per_object.size else float("nan")
        return m, m
    return _percentile_bootstrap(per_object.mean(axis=1), n_boot, seed, level)


def table_ci(table: SuccessTable) -> tuple[float, float] | None:
    """:func:`bootstrap_ci` over the table's complete objects; ``None`` when no object is complete."""
    complete = table.complete()
    return bootstrap_ci(complete) if len(complete) else None


def paired_diff_ci(a: SuccessTable, b: SuccessTable, n_boot: int = N_BOOT, seed: int = 0,
                   level: float = 0.95) -> tuple[float, float, float]:
    """Mean and bootstrap CI of success(a) − success(b) over the objects complete in both, objects resampled jointly.

    Paired design: ``a`` and ``b`` must be the same episodes — for every object and repeat present in both,
    each of ``a``'s runs used the seed ``b`` used (otherwise ``ValueError``).  Each object contributes its
    mean success in ``a`` minus its mean in ``b``.
    """
    ok_a = ~np.isnan(a.success).any(axis=1)
    ok_b = ~np.isnan(b.success).any(axis=1)
    ids = sorted({o for o, ok in zip(a.object_ids, ok_a) if ok} & {o for o, ok in zip(b.object_ids, ok_b) if ok})
    if not ids:
        raise ValueError("no object has all its episodes in both evaluations (expected the same protocol for both)")
    ra, rb = [a.object_ids.index(o) for o in ids], [b.object_ids.index(o) for o in ids]
    b_seed = {(o, rep): int(b.seeds[i, j]) for o, i in zip(ids, rb) for j, (_, rep) in enumerate(b.columns)}
    for o, i in zip(ids, ra):
        for j, (run, rep) in enumerate(a.columns):
            if (o, rep) in b_seed and b_seed[(o, rep)] != int(a.seeds[i, j]):
                raise ValueError(f"not paired: object {o} repeat {rep} has seed {int(a.seeds[i, j])} in run {run} of "
                                 f"the first evaluation and {b_seed[(o, rep)]} in the second (expected the same episodes)")
    d = a.success[ra].mean(axis=1) - b.success[rb].mean(axis=1)
    if len(d) < 2:
        return float(d.mean()), float(d.mean()), float(d.mean())
    lo, hi = _percentile_bootstrap(d, n_boot, seed, level)
    return float(d.mean()), lo, hi


def paired_diff(a: SuccessTable, b: SuccessTable) -> dict:
    """:func:`paired_diff_ci` as ``{"mean", "ci_lo", "ci_hi"}`` (what :func:`fmt_diff` prints and summaries store)."""
    return dict(zip(("mean", "ci_lo", "ci_hi"), paired_diff_ci(a, b)))


def wilson_ci(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for ``k`` successes in ``n`` trials (NaN for no trials)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def success_summary(records: Sequence[dict]) -> dict:
    """``episodes``, ``mean_success``, ``ci95_bootstrap_objects`` (:func:`table_ci`) and ``failure_reasons`` of one evaluation."""
    return {"episodes": len(records), "mean_success": mean_success(records),
            "ci95_bootstrap_objects": table_ci(success_table(records)), "failure_reasons": failure_counts(records)}


def seed_spread(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0.0 for one value) of per-seed results."""
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


# ------------------------------------------------------------------ episodes shared by two evaluations, a best-of set
def episode_key(record: dict) -> tuple[int, int, int]:
    """The identity of a protocol episode: ``(object_id, repeat, seed)``."""
    return int(record["object_id"]), int(record["repeat"]), int(record["seed"])


def shared_episodes(a: Sequence[Sequence[dict]], b: Sequence[Sequence[dict]]) -> tuple[list[list[dict]], list[list[dict]]]:
    """The runs of ``a`` and of ``b`` (each a list of runs: one evaluation per seed) cut to the episodes
    (:func:`episode_key`) that the other side holds too; runs left empty are dropped.

    A paired comparison is made only on these: the same object, repetition and episode seed on both sides.
    """
    ka = {episode_key(r) for rs in a for r in rs}
    kb = {episode_key(r) for rs in b for r in rs}
    cut_a = [[r for r in rs if episode_key(r) in kb] for rs in a]
    cut_b = [[r for r in rs if episode_key(r) in ka] for rs in b]
    return [rs for rs in cut_a if rs], [rs for rs in cut_b if rs]


def best_of(record_sets: Sequence[Sequence[dict]], failure: str = "no_variant_succeeded") -> list[dict]:
    """One record per episode that every set holds, successful when *any* set succeeded in it.

    This is the ceiling of a grid of open-loop variants run on the same episodes (what picking the right
    variant per episode could reach).  A failed episode gets the reason ``failure``; records are in the
    order of the first set.
    """
    if not record_sets:
        return []
    keys = set.intersection(*({episode_key(r) for r in rs} for rs in record_sets))
    ok: dict[tuple[int, int, int], bool] = {}
    for rs in record_sets:
        for r in rs:
            k = episode_key(r)
            if k in keys:
                ok[k] = ok.get(k, False) or bool(r["success"])
    out = []
    for r in record_sets[0]:
        k = episode_key(r)
        if k in keys:
            out.append({"object_id": k[0], "repeat": k[1], "seed": k[2], "success": ok[k],
                        "reason": "success" if ok[k] else failure})
    return out


# ------------------------------------------------------------------ aggregate estimators over runs and objects
def run_object_scores(table: SuccessTable) -> np.ndarray:
    """Runs × objects: each run's mean success on each object over its repetitions (NaN where it has none).

    The score matrix of the aggregate estimators below: the *runs* are the training seeds of a recipe (one
    run for a scripted policy), the *tasks* are the objects.
    """
    runs = sorted({run for run, _ in table.columns})
    out = np.full((len(runs), len(table.object_ids)), np.nan)
    for i, run in enumerate(runs):
        cols = [j for j, (r, _) in enumerate(table.columns) if r == run]
        block = table.success[:, cols]
        has = ~np.isnan(block).all(axis=1)
        out[i, has] = np.nanmean(block[has], axis=1)
    return out


def _complete_columns(*scores: np.ndarray) -> list[np.ndarray]:
    """The objects (columns) that have a score in every run of every matrix."""
    ok = np.ones(scores[0].shape[1], bool)
    for s in scores:
        ok &= ~np.isnan(s).any(axis=0)
    return [s[:, ok] for s in scores]


def _trimmed_mean_rows(values: np.ndarray) -> np.ndarray:
    """Mean of the middle 50 % of each row: ``floor(n / 4)`` values cut from each end of the sorted row."""
    n = values.shape[1]
    k = n // 4
    return np.sort(values, axis=1)[:, k: n - k].mean(axis=1)


def interquartile_mean(scores: np.ndarray) -> float:
    """Interquartile mean (IQM) of a runs × objects score matrix (:func:`run_object_scores`), Agarwal et al. 2021.

    R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville, M. G. Bellemare, "Deep Reinforcement Learning at the
    Edge of the Statistical Precipice", NeurIPS 2021: the mean of the middle 50 % of all run × task scores,
    pooled — ``floor(n / 4)`` of the ``n`` sorted scores are cut from each end (the 25 % trimmed mean).  Only
    objects with a score in every run count.  NaN for no score.
    """
    (s,) = _complete_columns(np.asarray(scores, float))
    return float(_trimmed_mean_rows(s.reshape(1, -1))[0]) if s.size else float("nan")


def interquartile_mean_ci(scores: np.ndarray, n_boot: int = N_BOOT, seed: int = 0,
                          level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of :func:`interquartile_mean`, resampling objects (columns; each with all its runs).

    Agarwal et al. resample the runs within each task; here the objects are resampled, as for every other
    interval of this module, because the objects are the main source of variance (a scripted policy has one
    run).  Fewer than two objects: the IQM itself.
    """
    (s,) = _complete_columns(np.asarray(scores, float))
    if s.shape[1] < 2:
        m = interquartile_mean(s) if s.size else float("nan")
        return m, m
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, s.shape[1], size=(n_boot, s.shape[1]))
    boot = _trimmed_mean_rows(s[:, idx].transpose(1, 0, 2).reshape(n_boot, -1))
    lo, hi = np.quantile(boot, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def _improvement_per_object(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per object: the share of (run of x, run of y) pairs in which x scores higher, ties counting half."""
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return gt + 0.5 * eq


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) of Agarwal et al. 2021 for two runs × objects score matrices over the same objects (columns).

    For each object, the probability that a run of ``x`` scores higher than a run of ``y`` (the Mann-Whitney
    U statistic divided by the number of run pairs; a tie counts one half), averaged over the objects that
    have scores in every run of both.  0.5: neither is better.  NaN when no object is shared.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"the score matrices cover {x.shape[1]} and {y.shape[1]} objects (expected the same objects)")
    x, y = _complete_columns(x, y)
    return float(_improvement_per_object(x, y).mean()) if x.shape[1] else float("nan")


def probability_of_improvement_ci(x: np.ndarray, y: np.ndarray, n_boot: int = N_BOOT, seed: int = 0,
                                  level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of :func:`probability_of_improvement`, resampling the objects jointly for both."""
    x, y = _complete_columns(np.asarray(x, float), np.asarray(y, float))
    p = _improvement_per_object(x, y)
    if len(p) < 2:
        m = float(p.mean()) if len(p) else float("nan")
        return m, m
    return _percentile_bootstrap(p, n_boot, seed, level)


def roc_auc(score, label) -> float:
    """Area under the ROC curve of ``score`` for the binary ``label``: the chance that a random positive scores
    above a random negative, a tie counting one half (the Mann-Whitney U statistic over the positive-negative
    pairs).  0.5: the score carries no information.  NaN when either class is empty."""
    score, label = np.asarray(score, float), np.asarray(label)
    if score.shape != label.shape or not np.isin(label, (0, 1)).all():
        raise ValueError(f"need one 0/1 label per score, got shapes {score.shape} and {label.shape}")
    pos, neg = score[label == 1], score[label == 0]
    if not len(pos) or not len(neg):
        return float("nan")
    return float(((pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum())
                 / (len(pos) * len(neg)))


# ------------------------------------------------------------------ training curves
def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` entries, NaNs ignored (NaN where a window holds none)."""
    if window < 1:
        raise ValueError(f"window must be >= 1 entry, got {window}")
    y = np.asarray(y, float)
    out = np.full_like(y, np.nan)
    for i in range(len(y)):
        seg = y[max(0, i - window + 1): i + 1]
        seg = seg[np.isfinite(seg)]
        if len(seg):
            out[i] = seg.mean()
    return out


def curve_mean_std(runs: Sequence[dict[str, np.ndarray]], key: str, window: int,
                   grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over runs (seeds) of column ``key`` smoothed by :func:`moving_average`, on the ``step`` grid ``grid``."""
    ys = []
    for r in runs:
        y = moving_average(r[key], window)
        ok = np.isfinite(y)
        ys.append(np.interp(grid, r["step"][ok], y[ok], left=np.nan, right=np.nan))
    ys = np.array(ys)
    return np.nanmean(ys, 0), np.nanstd(ys, 0)


def curve_ci(runs: Sequence[dict[str, np.ndarray]], key: str, window: int, grid: np.ndarray,
             level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (seeds) of column ``key`` (smoothed as in :func:`curve_mean_std`) and its Student-t
    confidence band, ``mean ± t(level, n - 1) · sd / sqrt(n)`` with ``n`` the runs that reach a grid point;
    the band is the mean itself where only one run does."""
    ys = []
    for r in runs:
        y = moving_average(r[key], window)
        ok = np.isfinite(y) & np.isfinite(r["step"])
        ys.append(np.interp(grid, r["step"][ok], y[ok], left=np.nan, right=np.nan) if ok.any()
                  else np.full(len(grid), np.nan))
    ys = np.array(ys)
    n = np.isfinite(ys).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(ys, 0) / np.maximum(n, 1), np.nan)
        sq = np.nansum((ys - mean) ** 2, 0)
        sd = np.sqrt(np.where(n > 1, sq / np.maximum(n - 1, 1), 0.0))
    half = np.array([_t_quantile(1 - (1 - level) / 2, int(k) - 1) if k > 1 else 0.0 for k in n]) * sd / np.sqrt(np.maximum(n, 1))
    return mean, mean - half, mean + half


def _t_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile of Student's t distribution with ``dof`` degrees of freedom."""
    from scipy.stats import t

    return float(t.ppf(p, dof))


# ------------------------------------------------------------------ presentation
def md_row(cells: Sequence) -> str:
    """One row of a markdown table (an empty cell is written ``| |``)."""
    return "|" + "|".join(f" {c} " if str(c) else " " for c in cells) + "|"


def fmt_pct(x: float | None) -> str:
    """A fraction as a percentage with one decimal (``—`` for none)."""
    return "—" if x is None else f"{100 * x:.1f}"


def fmt_ci(c: Sequence[float] | None) -> str:
    """An interval of fractions as ``[lo, hi]`` in percent (``—`` for none)."""
    return "—" if not c else f"[{100 * c[0]:.1f}, {100 * c[1]:.1f}]"


def fmt_diff(d: dict | None) -> str:
    """A paired difference ``{"mean", "ci_lo", "ci_hi"}`` as signed points with its CI (``—`` for none)."""
    return "—" if not d else f"{100 * d['mean']:+.1f} [{100 * d['ci_lo']:+.1f}, {100 * d['ci_hi']:+.1f}]"
