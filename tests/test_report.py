"""``multifinger report`` on small hand-made evaluation folders, against hand-computed numbers; the page in a
headless browser; ``multifinger episode``'s replay against the evaluator's record.

The synthetic results (:func:`make_results`):

* ``paper/eval_baseline`` — the reference: test objects 0, 10, 20 × 2 repetitions, one success per object;
* ``paper/eval_sac_seed0``, ``paper/eval_sac_seed1`` — two seeds of one SAC recipe (their training runs in
  ``paper/train_sac_seed*``), on the same episodes: seed 0 always succeeds, seed 1 in repetition 0 only;
* ``screen/eval_f04`` — another baseline setting on 3 episodes, two of them the reference's, one with
  another seed (not paired);
* ``grasp`` — a grasp ceiling of two variants on 4 train objects.

:func:`make_decision_results` adds per-episode decisions (the grasp parameters by object class).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main
from agents.evaluation import episode_seed

ROOT = Path(__file__).resolve().parents[1]
TEST_IDS = (0, 10, 20)
TRAIN_IDS = (1, 2, 3, 4)


def _spec(policy="baseline", split="test", repeats=2, limit=None, kwargs=None, overrides=None) -> dict:
    return {"policy": policy, "split": split, "repeats": repeats, "limit": limit, "base_seed": 0, "planner": "ggcnn",
            "policy_kwargs": kwargs or {}, "task_overrides": overrides or {}}


def _rec(obj: int, rep: int, ok: bool, reason: str = "not_lifted", seed: int | None = None) -> dict:
    return {"object_id": obj, "repeat": rep, "seed": episode_seed(0, rep, obj) if seed is None else seed,
            "success": ok, "reason": "success" if ok else reason, "error": "", "max_lift_m": 0.1 if ok else 0.0,
            "agent_steps": 0, "num_grasps": 1, "sim_time_s": 10.0}


def _evaluation(folder: Path, spec: dict, records: list[dict], commit: str | None = None) -> None:
    folder.mkdir(parents=True)
    meta = {"spec": spec, "spec_key": "0" * 16, **({"code_commit": commit} if commit else {})}
    (folder / "meta.json").write_text(json.dumps(meta))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def _training(folder: Path, seed: int, checkpoint: str) -> None:
    folder.mkdir(parents=True)
    config = {"algo": "sac", "seed": seed, "total_steps": 200, "lr": 0.0003, "added_later": None}
    if seed:  # saved by later code: without the unset setting, with two settings added since, at their defaults
        config = {**{k: v for k, v in config.items() if k != "added_later"}, "env_workers": 0, "compile": False}
    (folder / "config.json").write_text(json.dumps(config))
    (folder / "summary.json").write_text(json.dumps({"algo": "sac", "seed": seed, "final_checkpoint": checkpoint}))
    rows = ["step,episode,episode_reward,success,entropy,alpha"]
    rows += [f"{50 * (i + 1)},{i},{900 + i + seed},{i % 2 == 0},{1.0 - 0.1 * i},{0.1 / (i + 1)}" for i in range(8)]
    (folder / "train.csv").write_text("\n".join(rows) + "\n")


def make_results(root: Path) -> Path:
    """The synthetic results folder described in the module's docstring."""
    res = root / "results"
    base = [_rec(0, 0, True), _rec(0, 1, False), _rec(10, 0, False, "dropped_before_target"), _rec(10, 1, True),
            _rec(20, 0, True), _rec(20, 1, False)]
    _evaluation(res / "paper" / "eval_baseline", _spec(), base)
    for s in (0, 1):
        ck = f"runs/sac/seed{s}/final.pt"
        recs = [_rec(o, r, s == 0 or r == 0) for o in TEST_IDS for r in (0, 1)]
        _evaluation(res / "paper" / f"eval_sac_seed{s}", _spec("sac", kwargs={"checkpoint": ck}), recs,
                    commit=f"abc{s}")
        _training(res / "paper" / f"train_sac_seed{s}", s, ck)
    _evaluation(res / "screen" / "eval_f04", _spec(repeats=1, limit=3, kwargs={"close_command_rad": 0.4}),
                [_rec(0, 0, False), _rec(10, 0, True), _rec(20, 0, True, seed=12345)])
    grasp = res / "grasp"
    for name, oks in (("synergy", [1, 0, 0, 0]), ("wide", [0, 1, 0, 0])):
        _evaluation(grasp / "variants" / name, _spec("grasp_variant", "train", 1, kwargs={"grasp": 0},
                                                     overrides={"action_mode": "episode"} if name == "wide" else None),
                    [_rec(o, 0, bool(k)) for o, k in zip(TRAIN_IDS, oks)])
    (grasp / "summary.json").write_text("{}")
    return res


@pytest.fixture
def results(tmp_path) -> Path:
    return make_results(tmp_path)


def _report(results: Path, out: Path, *extra: str) -> dict:
    code = main(["report", str(results), "--reference", "baseline", "--out", str(out), "--no-media", *extra])
    assert code == 0
    return json.loads((out / "table.json").read_text())


# ------------------------------------------------------------------ the table against hand-computed numbers
def test_table_values_by_hand(results, tmp_path, capsys):
    table = _report(results, tmp_path / "report", "--table", str(tmp_path / "copy" / "table.json"))
    rows = {r["name"]: r for r in table["rows"]}
    assert table["reference"] == "paper/baseline"
    assert list(rows)[0] == "paper/baseline"  # the reference first, then its protocol's rows
    assert set(rows) == {"paper/baseline", "paper/sac", "screen/f04", "grasp/synergy", "grasp/wide", "grasp/ceiling"}

    ref = rows["paper/baseline"]
    assert (ref["kind"], ref["policy"], ref["seeds"], ref["episodes"], ref["objects"]) == ("scripted", "baseline", [], 6, 3)
    assert ref["success"] == 0.5 and ref["ci95"] == [0.5, 0.5]  # every object 1 of 2
    assert ref["diff_vs_reference"] is None and ref["paired_episodes"] is None
    assert ref["failure_reasons"] == {"dropped_before_target": 1, "not_lifted": 2, "success": 3}

    sac = rows["paper/sac"]  # the two seeds pooled: their configs differ only in the seed, an unset setting
    # and settings at their defaults
    assert (sac["kind"], sac["policy"], sac["seeds"], sac["episodes"], sac["objects"]) == ("learned", "sac", [0, 1], 12, 3)
    assert sac["config"] == "recipe paper/train_sac_seed*/config.json"
    assert sac["success"] == 0.75 and sac["ci95"] == [0.75, 0.75]  # every object 3 of 4
    assert sac["diff_vs_reference"] == {"mean": 0.25, "ci95": [0.25, 0.25]} and sac["paired_episodes"] == 12
    assert [p["success"] for p in sac["per_seed"]] == [1.0, 0.5]
    assert sac["commits"] == ["abc0", "abc1"] and ref["commits"] == []  # the code each seed was evaluated with
    # scores (runs × objects) [[1, 1, 1], [.5, .5, .5]]: 6 values, 1 cut from each end → (.5 + .5 + 1 + 1) / 4
    assert sac["iqm"] == {"value": 0.75, "ci95": [0.75, 0.75]}
    # per object: P(1 > .5) = 1 and P(.5 = .5) = one half → 0.75
    assert sac["probability_of_improvement"] == {"value": 0.75, "ci95": [0.75, 0.75]}

    f04 = rows["screen/f04"]  # 3 episodes; object 20's has another seed than the reference's: not paired
    assert f04["success"] == pytest.approx(2 / 3, abs=1e-6) and f04["paired_episodes"] == 2
    # paired per object: object 0: 0 − 1 = −1, object 10: 1 − 0 = +1 → mean 0; two objects resampled:
    # means −1, 0, +1 with probabilities 1/4, 1/2, 1/4 → the 2.5 % and 97.5 % points are −1 and +1
    assert f04["diff_vs_reference"] == {"mean": 0.0, "ci95": [-1.0, 1.0]}
    assert f04["protocol"] == "test, first 3 objects × 1" and f04["config"] == "policy close_command_rad=0.4"

    ceiling = rows["grasp/ceiling"]  # some variant succeeds on objects 1 and 2 of 4
    assert (ceiling["kind"], ceiling["success"], ceiling["episodes"]) == ("ceiling", 0.5, 4)
    assert ceiling["diff_vs_reference"] is None and ceiling["paired_episodes"] == 0  # the train split: no shared episodes
    assert rows["grasp/synergy"]["success"] == 0.25

    assert json.loads((tmp_path / "copy" / "table.json").read_text()) == table
    out = capsys.readouterr().out
    assert "paper/sac" in out and "+25.0 [+25.0, +25.0]" in out


def test_pages_and_figures(results, tmp_path):
    out = tmp_path / "report"
    _report(results, out)
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == ["curves_paper-sac.png", "failures.png", "objects_test.png", "objects_train.png", "success.png"]
    page = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    for name in figures:
        assert f'src="figures/{name}"' in page and f"(figures/{name})" in md
    assert "http://" not in page and "https://" not in page  # nothing fetched at view time
    assert ("| paper/sac | learned | sac | test × 2 | 2 | 12 | 3 | 75.0 (seeds 75.0 ± 35.4) | [75.0, 75.0] | "
            "+25.0 [+25.0, +25.0] | 12 | 75.0 [75.0, 75.0] | 0.75 [0.75, 0.75] |") in md
    assert "| paper/baseline (reference) | scripted | baseline |" in md
    from PIL import Image

    for name in figures:
        with Image.open(out / "figures" / name) as im:
            assert im.size[0] > 200 and im.size[1] > 100
    # the same inputs give the same files; a picture no longer shown is removed
    before = {p: p.read_bytes() for p in [out / "table.json", out / "report.md", out / "index.html"]}
    (out / "figures" / "stale.png").write_bytes(b"old")
    _report(results, out)
    assert {p: p.read_bytes() for p in before} == before
    assert not (out / "figures" / "stale.png").exists()


def test_an_evaluation_folder_alone_and_no_reference(results, tmp_path):
    code = main(["report", str(results / "screen" / "eval_f04"), "--out", str(tmp_path / "r"), "--no-media"])
    assert code == 0
    table = json.loads((tmp_path / "r" / "table.json").read_text())
    assert table["reference"] is None and [r["name"] for r in table["rows"]] == ["f04"]
    assert table["rows"][0]["diff_vs_reference"] is None


def test_a_copied_evaluation_is_counted_once(results, tmp_path):
    shutil.copytree(results / "paper" / "eval_sac_seed1", results / "copies" / "eval_sac_seed1")
    table = _report(results, tmp_path / "r")
    sac = next(r for r in table["rows"] if r["name"] == "paper/sac")
    assert sac["episodes"] == 12 and sac["seeds"] == [0, 1]
    notes = (tmp_path / "r" / "report.md").read_text().split("## Notes")[1]
    assert "eval_sac_seed1: the same episode records as" in notes and "left out" in notes


def test_a_checkpoint_written_from_another_folder_finds_its_training_run(results, tmp_path):
    # the evaluation names the checkpoint by an absolute path, its run's summary relative to the working directory
    recs = [_rec(o, r, True) for o in TEST_IDS for r in (0, 1)]
    _evaluation(results / "moved" / "eval_sac_seed0", _spec("sac", kwargs={"checkpoint": "/box/work/runs/moved/seed0/final.pt"}), recs)
    _training(results / "moved" / "train_sac_seed0", 0, "runs/moved/seed0/final.pt")
    config = results / "moved" / "train_sac_seed0" / "config.json"  # another recipe than paper/'s
    config.write_text(json.dumps({**json.loads(config.read_text()), "total_steps": 400}))
    # two different runs under one runs-relative name: neither is taken, and no machine path is shown
    _evaluation(results / "twice" / "eval_sac_seed0", _spec("sac", kwargs={"checkpoint": "/box/work/runs/twice/seed0/final.pt"}), recs)
    for name, seed in (("train_a_seed0", 0), ("train_b_seed1", 1)):
        _training(results / "twice" / name, seed, "runs/twice/seed0/final.pt")
    rows = {r["name"]: r for r in _report(results, tmp_path / "r")["rows"]}
    assert rows["moved/sac"]["config"] == "recipe moved/train_sac_seed*/config.json" and rows["moved/sac"]["seeds"] == [0]
    assert rows["twice/sac"]["config"] == "checkpoint runs/twice/seed*/final.pt"


# ------------------------------------------------------------------ grasp parameters by object class
# test objects by their smallest extent (cm): 110: 1.66, 60: 2.10 | 0: 2.50, 70: 2.52 | 30: 6.14, 10: 6.16; the
# terciles of these six lie at 2.37 and 3.73 cm, so each pair is one class
FLAT, MIDDLE, THICK = (110, 60), (0, 70), (30, 10)
EPISODE_OVERRIDES = {"action_mode": "episode", "episode_action.centre_commands_rad": [0.1, 0.2, 0.3, 0.25],
                     "episode_action.centre_close_time_s": 1.5}
# (seed, object, action, the grasp by hand: yaw offset deg, palm reach cm, closing time s, f0..f3 rad), from
# yaw = a0 · 45°, reach = 8 + a1 · 3 cm, time = 1.5 s · 2^a2, f_i = centre_i + a_{3+i} · 0.2 clipped to ±0.4
DECISIONS = [
    (0, 110, [0, 0, 0, 0, 0, 0, 0], [0, 8, 1.5, 0.1, 0.2, 0.3, 0.25]),
    (0, 60, [1, -1, 1, 0.5, 0.5, 0.5, 0.5], [45, 5, 3, 0.2, 0.3, 0.4, 0.35]),
    (1, 110, [-0.5, 1, -1, -0.5, 0, 0, 0], [-22.5, 11, 0.75, 0, 0.2, 0.3, 0.25]),
    (1, 60, [0.5, 0.5, 0, 0, 0, 0, 0], [22.5, 9.5, 1.5, 0.1, 0.2, 0.3, 0.25]),
    (0, 0, [0, 0, -0.5, 0, 0, 0, 0], [0, 8, 1.5 / 2 ** 0.5, 0.1, 0.2, 0.3, 0.25]),
    (0, 70, [-1, 0, 0, 0, 0, 0, -1], [-45, 8, 1.5, 0.1, 0.2, 0.3, 0.05]),
    (1, 70, [0.4, 0, 0, 0, 1, 0, 0], [18, 8, 1.5, 0.1, 0.4, 0.3, 0.25]),
    (0, 30, [0, 0, 0, 0, 0, 1, 0], [0, 8, 1.5, 0.1, 0.2, 0.4, 0.25]),  # f2 = 0.5 clipped to the range's 0.4
    (0, 10, [0, 0, 0.5, -1, -1, -1, -1], [0, 8, 1.5 * 2 ** 0.5, -0.1, 0, 0.1, 0.05]),
    (1, 30, [0.2, -0.2, 0, 0, 0, 0, 0], [9, 7.4, 1.5, 0.1, 0.2, 0.3, 0.25]),
    (1, 10, [0, 0, 0, 0, 0, 0, 0], [0, 8, 1.5, 0.1, 0.2, 0.3, 0.25]),
]


def make_decision_results(root: Path) -> Path:
    """Two seeds of a per-episode policy on the six objects above (seed 1's episode of object 0 ended before its
    decision: no transition), and a per-step baseline on the same episodes (no decisions)."""
    res = root / "decisions"
    objects = FLAT + MIDDLE + THICK
    _evaluation(res / "eval_baseline", _spec(repeats=1), [_rec(o, 0, True) for o in objects])
    for s in (0, 1):
        recs = [_rec(o, 0, True) | {"transition": {"layout": "full", "observation": [], "action": a}}
                for seed, o, a, _ in DECISIONS if seed == s]
        if s == 1:
            recs.append(_rec(0, 0, False, "physics_error"))
        spec = _spec("sac", repeats=1, kwargs={"checkpoint": f"runs/ep/seed{s}/final.pt"}, overrides=EPISODE_OVERRIDES)
        _evaluation(res / f"eval_ep_seed{s}", spec, recs)
    return res


def _rows(res: Path):
    from agents import report

    return report.build_rows(*report.discover([res]))[0]


def _mean_sd_of(cell: str) -> tuple[float, float]:
    mean, sd = cell.split(" ± ")
    return float(mean), float(sd)


def test_grasp_parameters_by_object_class_by_hand(tmp_path):
    from agents import report

    res = make_decision_results(tmp_path)
    header, body = report.grasp_parameter_table(_rows(res))
    assert header == ["policy", "class", "yaw offset (deg)", "palm reach (cm)", "closing time (s)",
                      "f0 (rad)", "f1 (rad)", "f2 (rad)", "f3 (rad)"]
    assert [line[:2] for line in body] == [  # the per-step baseline has no line
        ["ep", "flat (< 2.4 cm), 2 objects, 4 episodes"], ["ep", "middle, 2 objects, 3 episodes"],
        ["ep", "thick (≥ 3.7 cm), 2 objects, 4 episodes"]]
    for line, objects in zip(body, (FLAT, MIDDLE, THICK)):
        by_hand = np.array([grasp for _, o, _, grasp in DECISIONS if o in objects])
        for cell, values, decimals in zip(line[2:], by_hand.T, (1, 2, 2, 3, 3, 3, 3)):
            mean, sd = _mean_sd_of(cell)
            half_unit = 0.5 * 10 ** -decimals + 1e-9  # the cell's rounding
            assert mean == pytest.approx(values.mean(), abs=half_unit), (line[1], cell)
            assert sd == pytest.approx(values.std(ddof=1), abs=half_unit), (line[1], cell)

    out = tmp_path / "report"
    assert main(["report", str(res), "--out", str(out), "--no-media"]) == 0
    md, page = (out / "report.md").read_text(), (out / "index.html").read_text()
    assert "Grasp parameters by object class" in md and report.markdown_table(header, body) in md
    assert "f0 and f2 close towards each other along the best grasp's closing axis" in md
    assert md.index("Success and the most common failure by the test objects") < md.index("Grasp parameters by")
    assert '<table class="grasp-parameters">' in page and "thick (≥ 3.7 cm), 2 objects, 4 episodes" in page


def test_no_grasp_parameter_table_without_decisions(results, tmp_path):
    out = tmp_path / "report"
    _report(results, out)
    assert "Grasp parameters by object class" not in (out / "report.md").read_text()
    assert "grasp-parameters" not in (out / "index.html").read_text()


def test_decisions_need_the_per_episode_action_mode(tmp_path):
    from agents import report

    res = tmp_path / "decisions"
    recs = [_rec(o, 0, True) | {"transition": {"layout": "full", "observation": [], "action": [0] * 7}}
            for o in FLAT + MIDDLE]
    _evaluation(res / "eval_ep", _spec(repeats=1, overrides={"action_mode": "absolute"}), recs)
    with pytest.raises(ValueError, match=r"eval_ep/meta.json give action_mode 'absolute', not 'episode'"):
        report.grasp_parameter_table(_rows(res))
    bad = [recs[0] | {"transition": {"action": [0] * 6}}] + recs[1:]
    shutil.rmtree(res)
    _evaluation(res / "eval_ep", _spec(repeats=1, overrides=EPISODE_OVERRIDES), bad)
    with pytest.raises(ValueError, match=r"episodes.jsonl: the episode of object 110, repetition 0: action must "
                                         r"have shape \(7,\)"):
        report.grasp_parameter_table(_rows(res))


# ------------------------------------------------------------------ the page in a browser
def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def check_page(index: Path, screenshot: Path | None = None) -> list[str]:
    """Problems of the page in headless Chromium: console errors, failed loads, missing images, an empty table."""
    from playwright.sync_api import sync_playwright

    problems: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_browser(), args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda r: problems.append(f"failed to load {r.url}"))
            page.goto(index.resolve().as_uri(), wait_until="load")
            broken = page.evaluate("() => Array.from(document.images)"
                                   ".filter(i => !i.complete || i.naturalWidth === 0).map(i => i.getAttribute('src'))")
            problems += [f"image not shown: {src}" for src in broken]
            cells = page.evaluate("() => Array.from(document.querySelectorAll('#comparison tbody tr'))"
                                  ".map(r => r.cells.length && r.cells[0].textContent.trim())")
            if not cells or not all(cells):
                problems.append(f"the comparison table is empty ({len(cells)} rows)")
            if page.evaluate("() => document.images.length") == 0:
                problems.append("the page shows no image")
            if screenshot is not None:
                page.screenshot(path=str(screenshot), full_page=True)
        finally:
            browser.close()
    return problems


def test_the_page_in_headless_chromium(results, tmp_path):
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright; the browser is Debian's chromium)")
    if _browser() is None:
        pytest.skip("no Chromium found on PATH (apt-get install chromium)")
    out = tmp_path / "report"
    _report(results, out)
    shot = Path(os.environ.get("REPORT_SCREENSHOT", tmp_path / "page.png"))
    assert check_page(out / "index.html", shot) == []
    assert shot.stat().st_size > 10_000
    # the check itself sees a missing picture and an empty table
    (out / "figures" / "failures.png").unlink()
    page = (out / "index.html").read_text()
    start = page.index('<table class="comparison"')
    tbody = page.index("<tbody>", start)
    (out / "index.html").write_text(page[:tbody] + "<tbody></tbody></table>" + page[page.index("</table>", start) + 8:])
    problems = check_page(out / "index.html")
    assert any("failures.png" in p for p in problems) and any("table is empty" in p for p in problems), problems


# ------------------------------------------------------------------ episodes
def test_replay_gives_the_evaluators_record_and_writes_every_format(tmp_path):
    """A frame-capturing replay changes nothing: its record is bit-equal to the evaluator's for that episode."""
    from agents import media
    from agents.evaluation import EvalSpec, episode_runner, run_episode

    spec = EvalSpec(policy="baseline", repeats=1, limit=1)
    seed = episode_seed(0, 0, 0)
    task, policy = episode_runner(spec)
    try:
        plain = run_episode(task, policy, 0, 0, seed)
    finally:
        task.scene.close()
    plain.pop("duration_s")
    ep = media.replay(spec, 0, seed, repeat=0, fps=5)
    assert ep.record == plain
    assert len(ep.frames) == len(ep.times_s) == len(ep.lifts_m) > 10 and ep.frames[0].shape == (240, 320, 3)
    assert 0 <= ep.start < len(ep.frames) - 1 and ep.frames[-1].std() > 5  # a picture, not a blank
    assert media.keyframe_indices(ep, 4)[0] == ep.start and media.keyframe_indices(ep, 4)[-1] == len(ep.frames) - 1

    from PIL import Image

    media.write_episode(ep, tmp_path / "strip.png", "title", keyframes=4)
    with Image.open(tmp_path / "strip.png") as im:
        assert im.size[0] > 3 * im.size[1]  # frames side by side
    media.write_episode(ep, tmp_path / "ep.gif", "title")
    with Image.open(tmp_path / "ep.gif") as im:
        assert 2 <= im.n_frames <= len(ep.frames) - ep.start  # (identical frames in a row are merged)
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return
    media.write_episode(ep, tmp_path / "ep.mp4", "title")
    import imageio.v2 as imageio

    with imageio.get_reader(tmp_path / "ep.mp4") as reader:
        assert reader.get_data(0).shape == (240, 320, 3)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_report_with_episode_strips(results, tmp_path):
    """The reference's success and failure replayed (baseline, two episodes) and shown on the page."""
    out = tmp_path / "report"
    code = main(["report", str(results), "--reference", "baseline", "--out", str(out), "--media-for", "baseline"])
    assert code == 0
    strips = sorted(p.name for p in (out / "figures").glob("episode_*.png"))
    assert strips == ["episode_paper-baseline_failure.png", "episode_paper-baseline_success.png"]
    page = (out / "index.html").read_text()
    assert all(f'src="figures/{s}"' in page for s in strips)
    # the hand-made records are not what the physics gives: the page says so where they differ
    md = (out / "report.md").read_text()
    assert "## Episodes" in md and "### paper/baseline" in md
    assert np.all([f"(figures/{s})" in md for s in strips])


def test_a_row_of_another_scene_is_also_paired_with_the_synergy_of_its_scene(results, tmp_path):
    fast = {"scene.gripper.joint_speed_radps": 3.0}
    # that scene's synergy (the grasp variant with the synergy's parameters): 2 of the 6 episodes
    _evaluation(results / "fast" / "synergy", _spec("grasp_variant", kwargs={"grasp": 0, "yaw_offset_rad": 0.0},
                                                    overrides={"action_mode": "episode", **fast}),
                [_rec(o, r, (o, r) in {(0, 0), (10, 1)}) for o in TEST_IDS for r in (0, 1)])
    # a policy in that scene: 5 of 6, failing only on (20, 1)
    _evaluation(results / "fast" / "eval_policy", _spec("sac", kwargs={"checkpoint": "x.pt"}, overrides=fast),
                [_rec(o, r, (o, r) != (20, 1)) for o in TEST_IDS for r in (0, 1)])
    rows = {r["name"]: r for r in _report(results, tmp_path / "report")["rows"]}
    d = rows["fast/policy"]["diff_vs_scene_synergy"]
    # per object (mean over 2 repetitions): policy 1, 1, 0.5; synergy 0.5, 0.5, 0 → +0.5 on every object
    assert d == {"synergy": "fast/synergy", "mean": 0.5, "ci95": [0.5, 0.5], "paired_episodes": 6}
    assert rows["fast/policy"]["diff_vs_reference"]["mean"] == pytest.approx(5 / 6 - 0.5, abs=1e-6)
    assert "diff_vs_scene_synergy" not in rows["fast/synergy"]  # the synergy itself
    assert "diff_vs_scene_synergy" not in rows["paper/sac"]  # the reference's scene: its difference is the reference's
