"""multifinger.stats against hand-computed truth: intervals, tables, pairing, readers, curves."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from multifinger import stats

ROOT = Path(__file__).resolve().parents[1]


def _rec(obj, rep, ok, seed=None, reason=None):
    return {"object_id": obj, "repeat": rep, "seed": 1000 * obj + rep if seed is None else seed, "success": ok,
            "reason": reason or ("success" if ok else "not_lifted")}


def _records(grid):
    """{object: [success of repeat 0, 1, ...]} → records."""
    return [_rec(o, r, bool(ok)) for o, row in grid.items() for r, ok in enumerate(row)]


# ------------------------------------------------------------------ Wilson
def test_wilson_3_of_10_closed_form():
    # p = 0.3, n = 10, z = 1.959963984540054 (z² = 3.8414588206941254):
    # centre = (p + z²/2n) / (1 + z²/n) = (0.3 + 0.19207294103470627) / 1.3841458820694125 = 0.35550656...
    # half   = z · sqrt(p(1-p)/n + z²/4n²) / (1 + z²/n) = 1.959963984540054 · sqrt(0.021 + 0.009603647051735314) / 1.38414588...
    centre = (0.3 + 0.19207294103470627) / 1.3841458820694125
    half = 1.959963984540054 * math.sqrt(0.021 + 0.009603647051735314) / 1.3841458820694125
    lo, hi = stats.wilson_ci(3, 10)
    assert lo == pytest.approx(centre - half, abs=1e-12) and hi == pytest.approx(centre + half, abs=1e-12)
    assert (round(lo, 4), round(hi, 4)) == (0.1078, 0.6032)  # the tabulated Wilson interval of 3/10


def test_wilson_edges():
    lo, hi = stats.wilson_ci(0, 20)
    assert lo == pytest.approx(0.0, abs=1e-15) and 0.15 < hi < 0.17  # z²/(n + z²) = 0.1611
    assert hi == pytest.approx(3.8414588206941254 / (20 + 3.8414588206941254))
    assert all(math.isnan(x) for x in stats.wilson_ci(0, 0))


# ------------------------------------------------------------------ bootstrap over objects
def test_bootstrap_of_constant_object_means_is_that_constant():
    # every object succeeds 2 of 5 times (episodes differ, objects do not): a bootstrap over objects sees no spread
    table = stats.success_table(_records({o: [1, 0, 1, 0, 0] if o % 2 else [0, 0, 1, 1, 0] for o in range(20)}))
    lo, hi = stats.table_ci(table)
    assert lo == pytest.approx(0.4, abs=1e-12) and hi == pytest.approx(0.4, abs=1e-12)


def test_bootstrap_two_objects_by_enumeration():
    # object means [1, 0]: a resample of 2 objects has mean 0, 0.5, 1 with probability 1/4, 1/2, 1/4,
    # so the 2.5 % and 97.5 % quantiles are 0 and 1
    assert stats.bootstrap_ci(np.array([[1.0, 1.0], [0.0, 0.0]])) == (0.0, 1.0)
    # one object: the interval is the mean itself; none: NaN
    assert stats.bootstrap_ci(np.array([[1.0, 0.0, 0.0, 0.0]])) == (0.25, 0.25)
    assert all(math.isnan(x) for x in stats.bootstrap_ci(np.zeros((0, 5))))


def test_bootstrap_spread_matches_the_normal_approximation():
    # 100 objects, 30 always succeed: the bootstrap mean is ~N(0.3, 0.3·0.7/100) → 95 % ≈ 0.3 ± 1.96·0.0458
    table = np.array([[1.0] * 5] * 30 + [[0.0] * 5] * 70)
    lo, hi = stats.bootstrap_ci(table)
    assert lo == pytest.approx(0.3 - 1.96 * math.sqrt(0.21 / 100), abs=0.012)
    assert hi == pytest.approx(0.3 + 1.96 * math.sqrt(0.21 / 100), abs=0.012)
    assert stats.bootstrap_ci(table, seed=0) == stats.bootstrap_ci(table, seed=0)  # seeded


def test_incomplete_objects_are_left_out_of_the_object_ci():
    recs = _records({0: [1, 1], 1: [1, 1], 2: [0]})  # object 2 lacks repeat 1
    table = stats.success_table(recs)
    assert table.object_ids == (0, 1, 2) and table.columns == ((0, 0), (0, 1))
    assert np.isnan(table.success[2, 1]) and table.seeds[2, 1] == -1
    assert stats.table_ci(table) == (1.0, 1.0)
    assert table.repeat_success() == {0: pytest.approx(2 / 3), 1: 1.0}
    assert stats.table_ci(stats.success_table([])) is None


def test_committed_evaluation_numbers_are_reproduced_exactly():
    folder = ROOT / "results" / "paper-reproduction" / "eval_baseline"
    recs = stats.read_records(folder / "episodes.jsonl")
    committed = json.loads((folder / "summary.json").read_text())
    assert list(stats.table_ci(stats.success_table(recs))) == committed["ci95_bootstrap_objects"]
    assert list(stats.wilson_ci(sum(r["success"] for r in recs), len(recs))) == committed["ci95_wilson"]
    assert stats.failure_counts(recs) == committed["failure_reasons"]
    assert stats.mean_success(recs) == committed["mean_success"]


# ------------------------------------------------------------------ pooled seeds and paired differences
def test_pool_seeds_adds_runs_as_columns():
    a = _records({0: [1, 0], 1: [0, 0]})
    b = _records({0: [1, 1], 1: [1, 0]})
    t = stats.pool_seeds([a, b])
    assert t.columns == ((0, 0), (0, 1), (1, 0), (1, 1))
    assert t.success.tolist() == [[1, 0, 1, 1], [0, 0, 1, 0]]
    assert t.repeat_success() == {0: 0.75, 1: 0.25}


def test_paired_ci_of_identical_records_is_zero():
    recs = _records({o: [o % 3 == 0, o % 2 == 0, o % 5 == 0] for o in range(30)})
    t = stats.success_table(recs)
    assert stats.paired_diff_ci(t, t) == (0.0, 0.0, 0.0)


def test_paired_ci_of_always_vs_never_is_one():
    always = stats.success_table(_records({o: [1] * 5 for o in range(30)}))
    never = stats.success_table(_records({o: [0] * 5 for o in range(30)}))
    assert stats.paired_diff_ci(always, never) == (1.0, 1.0, 1.0)
    assert stats.paired_diff_ci(never, always) == (-1.0, -1.0, -1.0)


def test_paired_ci_by_hand_and_resampling_objects_jointly():
    # per-object differences: object 0: 1 − 0 = 1, object 1: 0.5 − 0.5 = 0 → mean 0.5, CI (0, 1) (two objects)
    a = stats.success_table(_records({0: [1, 1], 1: [0, 1]}))
    b = stats.success_table(_records({0: [0, 0], 1: [1, 0]}))
    assert stats.paired_diff_ci(a, b) == (0.5, 0.0, 1.0)
    # the same total successes, but each object's episodes move together: a shift that an unpaired bootstrap
    # would blur is exact when objects are resampled jointly (every object gains exactly 0.2)
    base = {o: [1, 0, 0, 0, 0] if o < 15 else [1, 1, 1, 0, 0] for o in range(30)}
    better = {o: [1, 1, 0, 0, 0] if o < 15 else [1, 1, 1, 1, 0] for o in range(30)}
    d = stats.paired_diff_ci(stats.success_table(_records(better)), stats.success_table(_records(base)))
    assert d == pytest.approx((0.2, 0.2, 0.2), abs=1e-12)


def test_paired_ci_pools_seeds_and_uses_common_objects():
    sac = stats.pool_seeds([_records({0: [1, 0], 1: [0, 0], 2: [1, 1]}), _records({0: [1, 1], 1: [0, 0]})])
    base = stats.success_table(_records({0: [0, 0], 1: [0, 0]}))
    # object 2 is missing from the second seed (incomplete) → objects 0, 1: diffs 0.75 and 0
    mean, lo, hi = stats.paired_diff_ci(sac, base)
    assert mean == 0.375 and (lo, hi) == (0.0, 0.75)


def test_paired_ci_refuses_different_episodes():
    a = stats.success_table([_rec(0, 0, True, seed=1), _rec(1, 0, False, seed=2)])
    b = stats.success_table([_rec(0, 0, True, seed=1), _rec(1, 0, False, seed=3)])
    with pytest.raises(ValueError, match="not paired: object 1 repeat 0 has seed 2"):
        stats.paired_diff_ci(a, b)
    with pytest.raises(ValueError, match="no object"):
        stats.paired_diff_ci(a, stats.success_table([_rec(5, 0, True)]))


def test_seed_spread():
    assert stats.seed_spread([0.1, 0.3]) == pytest.approx((0.2, math.sqrt(0.02)))
    assert stats.seed_spread([0.25]) == (0.25, 0.0)


# ------------------------------------------------------------------ records
def test_read_records_skips_a_cut_last_line_and_keeps_the_first_duplicate(tmp_path):
    p = tmp_path / "episodes.jsonl"
    lines = [json.dumps(_rec(0, 0, True)), "", json.dumps(_rec(1, 0, False)),
             json.dumps({**_rec(0, 0, False), "note": "second write"}), json.dumps(_rec(2, 0, True))[:25]]
    p.write_text("\n".join(lines))  # the last line was cut by a crash (no newline, not JSON)
    recs = stats.read_records(p)
    assert [(r["object_id"], r["success"]) for r in recs] == [(0, True), (1, False)]
    assert "note" not in recs[0]
    assert stats.read_records(tmp_path / "missing.jsonl") == []


def test_read_records_names_a_line_that_is_not_a_record(tmp_path):
    p = tmp_path / "episodes.jsonl"
    p.write_text(json.dumps(_rec(0, 0, True)) + "\n" + json.dumps({"wall_s": 3.0}) + "\n")
    with pytest.raises(ValueError, match=r"episodes.jsonl:2 is not an episode record"):
        stats.read_records(p)


def test_failure_counts_use_the_text_before_the_colon():
    recs = [_rec(0, 0, True), _rec(1, 0, False, reason="physics_divergence: NaN in base velocity"),
            _rec(2, 0, False, reason="physics_divergence: joint 3"), _rec(3, 0, False, reason="not_lifted")]
    assert stats.failure_counts(recs) == {"not_lifted": 1, "physics_divergence": 2, "success": 1}
    assert list(stats.failure_counts(recs)) == ["not_lifted", "physics_divergence", "success"]  # sorted
    assert stats.mean_success(recs) == 0.25 and math.isnan(stats.mean_success([]))


def test_by_object_groups_in_record_order():
    recs = [_rec(5, 0, True), _rec(2, 0, False), _rec(5, 1, False)]
    g = stats.by_object(recs)
    assert list(g) == [2, 5] and [r["repeat"] for r in g[5]] == [0, 1]


def test_success_summary_fields():
    s = stats.success_summary(_records({0: [1, 0], 1: [0, 0]}))
    assert list(s) == ["episodes", "mean_success", "ci95_bootstrap_objects", "failure_reasons"]
    assert s["episodes"] == 4 and s["mean_success"] == 0.25
    assert s["ci95_bootstrap_objects"] == (0.0, 0.5)  # object means [0.5, 0]: resample means 0, 0.25, 0.5
    assert s["failure_reasons"] == {"not_lifted": 3, "success": 1}


# ------------------------------------------------------------------ training curves
def test_read_columns_and_moving_average(tmp_path):
    p = tmp_path / "train.csv"
    p.write_text("step,episode_reward,note\n50,1,a\n100,,b\n150,3,c\n200,5,d\n")
    cols = stats.read_columns(p)
    assert set(cols) == {"step", "episode_reward"}  # the text column is left out
    assert np.isnan(cols["episode_reward"][1])
    assert np.allclose(stats.moving_average(cols["episode_reward"], 2), [1, 1, 3, 4])
    with pytest.raises(ValueError, match="window"):
        stats.moving_average(cols["episode_reward"], 0)
    (tmp_path / "empty.csv").write_text("step\n")
    with pytest.raises(ValueError, match="no data rows"):
        stats.read_columns(tmp_path / "empty.csv")


def test_curve_mean_std_over_seeds():
    a = {"step": np.array([0.0, 10.0]), "r": np.array([0.0, 10.0])}
    b = {"step": np.array([0.0, 10.0]), "r": np.array([2.0, 12.0])}
    m, s = stats.curve_mean_std([a, b], "r", 1, np.array([0.0, 5.0, 10.0]))
    assert np.allclose(m, [1, 6, 11]) and np.allclose(s, [1, 1, 1])


def test_formatting():
    assert stats.fmt_pct(0.318) == "31.8" and stats.fmt_pct(None) == "—"
    assert stats.fmt_ci((0.264, 0.37205)) == "[26.4, 37.2]" and stats.fmt_ci(None) == "—"
    assert stats.fmt_diff({"mean": -0.008, "ci_lo": -0.023, "ci_hi": 0.007}) == "-0.8 [-2.3, +0.7]"


# ------------------------------------------------------------------ shared episodes, best-of, aggregate estimators
def test_shared_episodes_keep_only_the_same_object_repeat_and_seed():
    a = [[_rec(0, 0, True), _rec(0, 1, False), _rec(1, 0, True)], [_rec(0, 0, False)]]
    b = [[_rec(0, 0, True), _rec(1, 0, False, seed=7), _rec(2, 0, True)]]
    cut_a, cut_b = stats.shared_episodes(a, b)
    assert [[(r["object_id"], r["repeat"]) for r in rs] for rs in cut_a] == [[(0, 0)], [(0, 0)]]
    assert [[(r["object_id"], r["repeat"]) for r in rs] for rs in cut_b] == [[(0, 0)]]  # object 1: another seed
    assert stats.shared_episodes([[_rec(5, 0, True)]], b) == ([], [])


def test_best_of_succeeds_where_any_set_does():
    a = [_rec(0, 0, True), _rec(1, 0, False), _rec(2, 0, False), _rec(3, 0, True)]
    b = [_rec(0, 0, False), _rec(1, 0, True), _rec(2, 0, False)]  # no object 3: left out
    out = stats.best_of([a, b])
    assert [(r["object_id"], r["success"], r["reason"]) for r in out] == [
        (0, True, "success"), (1, True, "success"), (2, False, "no_variant_succeeded")]


def test_run_object_scores_average_each_runs_repeats():
    t = stats.pool_seeds([_records({0: [1, 0], 1: [1, 1]}), _records({0: [0, 0], 1: [1]})])
    assert np.allclose(stats.run_object_scores(t), [[0.5, 1.0], [0.0, 1.0]])


def test_interquartile_mean_by_hand():
    # 8 scores sorted: 0 0 .2 .4 .6 .8 1 1 → floor(8/4) = 2 cut from each end → mean(.2, .4, .6, .8) = 0.5
    s = np.array([[0.0, 0.2, 0.6, 1.0], [0.0, 0.4, 0.8, 1.0]])
    assert stats.interquartile_mean(s) == pytest.approx(0.5)
    # 6 scores: floor(6/4) = 1 cut from each end
    assert stats.interquartile_mean(np.array([[1.0, 1, 1], [0.5, 0.5, 0.5]])) == pytest.approx(0.75)
    assert stats.interquartile_mean_ci(np.full((2, 5), 0.3)) == pytest.approx((0.3, 0.3))  # constant scores
    assert math.isnan(stats.interquartile_mean(np.full((1, 3), np.nan)))


def test_probability_of_improvement_by_hand():
    x = np.array([[1.0, 0.5], [0.0, 0.5]])  # two runs
    y = np.array([[0.5, 0.5]])  # one run
    # object 0: 1 > .5 (1), 0 < .5 (0) → 0.5; object 1: two ties → 0.5; mean 0.5
    assert stats.probability_of_improvement(x, y) == pytest.approx(0.5)
    assert stats.probability_of_improvement(np.ones((1, 3)), np.zeros((2, 3))) == 1.0
    assert stats.probability_of_improvement(y, y) == 0.5
    lo, hi = stats.probability_of_improvement_ci(np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]]))
    assert (lo, hi) == (0.5, 1.0)  # per object [1, 0.5]: resampled means 0.5, 0.75, 1 (percentile ends)
    with pytest.raises(ValueError, match="same objects"):
        stats.probability_of_improvement(np.ones((1, 2)), np.ones((1, 3)))


def test_aggregate_estimators_match_rliable_where_it_imports():
    try:
        from rliable import metrics
    except Exception as exc:  # noqa: BLE001 - rliable 1.2's dependency arch fails to import with pandas 3
        pytest.skip(f"rliable does not import here ({type(exc).__name__}); the hand-computed cases above stand")
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 6, size=(3, 40)) / 5, rng.integers(0, 6, size=(2, 40)) / 5
    assert stats.interquartile_mean(x) == pytest.approx(metrics.aggregate_iqm(x))
    assert stats.probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y))


def test_curve_ci_is_a_t_band_over_seeds():
    a = {"step": np.array([0.0, 10.0]), "r": np.array([0.0, 10.0])}
    b = {"step": np.array([0.0, 10.0]), "r": np.array([2.0, 12.0])}
    m, lo, hi = stats.curve_ci([a, b], "r", 1, np.array([0.0, 10.0]))
    # n = 2: sd = sqrt(2), t(0.975, 1) = 12.7062047361747 → half width 12.706 · sqrt(2) / sqrt(2) = 12.706
    assert np.allclose(m, [1, 11]) and np.allclose(hi - m, 12.7062047361747) and np.allclose(m - lo, 12.7062047361747)
    m1, lo1, hi1 = stats.curve_ci([a], "r", 1, np.array([5.0]))
    assert np.allclose([m1, lo1, hi1], 5.0)  # one seed: no band


def test_read_columns_reads_booleans(tmp_path):
    p = tmp_path / "train.csv"
    p.write_text("step,success\n1,True\n2,False\n3,\n")
    cols = stats.read_columns(p)
    assert np.allclose(cols["success"][:2], [1.0, 0.0]) and np.isnan(cols["success"][2])


def test_roc_auc_counts_the_positive_negative_pairs_in_order():
    # positives 0.35 and 0.8 against negatives 0.1 and 0.4: 3 of the 4 pairs in order
    assert stats.roc_auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    assert stats.roc_auc([0.8, 0.35, 0.4, 0.1], [0, 0, 1, 1]) == 0.25
    assert stats.roc_auc([1.0, 1.0], [0, 1]) == 0.5  # a tie counts one half
    assert np.isnan(stats.roc_auc([0.2, 0.3], [1, 1]))
    with pytest.raises(ValueError, match="one 0/1 label per score"):
        stats.roc_auc([0.2, 0.3], [0, 2])
