"""Task layer and evaluator: action map, observation layout, success judgement, statistics, folders."""

import json
import math

import numpy as np
import pytest

from agents.evaluation import EvalSpec, episode_seed, evaluate, summarise
from multifinger.stats import bootstrap_ci, wilson_ci
from multifinger.task import PickPlaceTask, TaskConfig, grasp_to_wrist_yaw, judge_success, observation_names

TARGET = (0.45, 0.20)


def judge(**kw):
    base = dict(lifted_m=0.10, carried_lift_m=0.10, final_xy=TARGET, on_table=True, touching_gripper=False,
                final_z_m=0.001, target_centre=TARGET, target_half_size=0.08)
    base.update(kw)
    return judge_success(**base)


def test_success_inside_region():
    assert judge() == (True, "success")
    assert judge(final_xy=(TARGET[0] + 0.079, TARGET[1] - 0.079))[0]


def test_outside_region():
    assert judge(final_xy=(TARGET[0] + 0.081, TARGET[1])) == (False, "outside_target")
    assert judge(final_xy=(0.45, -0.15)) == (False, "outside_target")


def test_never_lifted_even_if_in_region():
    # an object pushed (knocked) into the region without a lift is not a pick-and-place
    assert judge(lifted_m=0.01) == (False, "not_lifted")


def test_dropped_before_target():
    assert judge(carried_lift_m=0.0) == (False, "dropped_before_target")


def test_not_resting_on_table():
    assert judge(on_table=False, touching_gripper=True) == (False, "stuck_to_gripper")
    assert judge(on_table=False) == (False, "not_on_table")
    assert judge(final_z_m=0.05) == (False, "not_on_table")


def test_grasp_to_wrist_yaw_symmetry():
    # fingers sit at 45° + 90° k: a closing axis along +x needs the gripper turned by -45° = 45° mod 90°
    assert grasp_to_wrist_yaw(0.0) == pytest.approx(math.pi / 4)
    assert grasp_to_wrist_yaw(math.pi / 4) == pytest.approx(0.0)
    for y in np.linspace(0, math.pi, 7):
        assert 0.0 <= grasp_to_wrist_yaw(y) < math.pi / 2


def test_wilson_hand_values():
    lo, hi = wilson_ci(5, 10)
    # Wilson interval for p = 0.5, n = 10, z = 1.96: 0.5 ± 0.2685 (hand-computed)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
    assert wilson_ci(0, 10)[0] == pytest.approx(0.0, abs=1e-12)


def test_bootstrap_ci_brackets_mean_and_shrinks():
    rng = np.random.default_rng(1)
    small = (rng.random((20, 5)) < 0.4).astype(float)
    big = (rng.random((400, 5)) < 0.4).astype(float)
    lo_s, hi_s = bootstrap_ci(small)
    lo_b, hi_b = bootstrap_ci(big)
    assert lo_s <= small.mean() <= hi_s and lo_b <= big.mean() <= hi_b
    assert (hi_b - lo_b) < (hi_s - lo_s)
    assert bootstrap_ci(np.ones((10, 5))) == (1.0, 1.0)


def test_summary_counts():
    spec = EvalSpec(policy="baseline")
    recs = [{"object_id": o, "repeat": r, "seed": 10 * o + r, "success": (o + r) % 2 == 0,
             "reason": "success" if (o + r) % 2 == 0 else "not_lifted"} for o in range(4) for r in range(2)]
    s = summarise(recs, spec)
    assert s["episodes"] == 8 and s["mean_success"] == 0.5
    assert s["per_repeat_success"] == {"0": 0.5, "1": 0.5}
    assert s["failure_reasons"] == {"not_lifted": 4, "success": 4}


def test_episode_seeds_distinct_and_stable():
    seeds = {episode_seed(0, r, o) for r in range(5) for o in range(0, 1000, 10)}
    assert len(seeds) == 500
    assert episode_seed(0, 3, 40) == episode_seed(0, 3, 40)


def test_unknown_policy_and_split(tmp_path):
    with pytest.raises(ValueError, match="unknown policy 'nope'.*baseline"):
        evaluate(EvalSpec(policy="nope"), tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="unknown split 'val'"):
        evaluate(EvalSpec(policy="baseline", split="val"), tmp_path / "b", progress=False)


@pytest.fixture(scope="module")
def task():
    t = PickPlaceTask(TaskConfig(planner="geometric"))
    yield t
    t.scene.close()


def test_action_map_ranges(task):
    h, phi, f = task.action_to_command([-1, -1, -1, -1, -1, -1])
    assert (h, phi) == pytest.approx((0.11, 0.0)) and np.allclose(f, -0.4)
    h, phi, f = task.action_to_command([1, 1, 1, 1, 1, 1])
    assert (h, phi) == pytest.approx((0.20, math.pi / 2)) and np.allclose(f, 0.4)
    h, _, f = task.action_to_command([5, 0, 0, 0, 0, 0])  # clipped
    assert h == pytest.approx(0.20) and np.allclose(f, 0.0)
    a = np.array([0.3, -0.2, 0.1, 0.5, -0.7, 0.9])
    assert np.allclose(task.command_to_action(*task.action_to_command(a)), a, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        task.action_to_command([0, 0, 0])
    with pytest.raises(ValueError, match="finite"):
        task.action_to_command([0, 0, np.nan, 0, 0, 0])


def test_observation_layout_and_reward(task):
    obs, info = task.reset(300, seed=3)
    names = observation_names()
    assert obs.shape == (len(names),) == (103,) and obs.dtype == np.float32
    pos, yaw = task.scene.wrist_pose()
    assert obs[names.index("wrist_x")] == pytest.approx(pos[0], abs=1e-6)
    assert obs[names.index("grasp0_q")] == pytest.approx(task.grasps[0].quality, abs=1e-6)
    # fingers commanded straight: curvature far below a closed finger's (f = 0.2 -> about 10 1/m)
    k0 = names.index("kappa_f0_s0")
    assert np.all(np.abs(obs[k0:k0 + 40]) < 4.0)
    assert np.all(np.abs(obs[k0 + 40:]) <= 200.0)  # torsion clipped to the documented bound
    # the reward equals Eq. 9 computed by hand from the scene's read-outs
    tips, c = task.scene.tip_positions(), task.scene.object_state().centre_m
    hand = sum(5 * math.exp(-np.linalg.norm(t - c)) for t in tips)
    assert task.reward() == pytest.approx(hand, rel=1e-9)
    obs2, r, term, trunc, info = task.step(np.zeros(6))
    assert info["step"] == 1 and not term and not trunc


def test_evaluate_end_to_end_and_refuses_mixing(tmp_path):
    spec = EvalSpec(policy="baseline", repeats=1, limit=2, planner="geometric")
    s = evaluate(spec, tmp_path, progress=False)
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2 and s["episodes"] == 2
    assert {json.loads(x)["object_id"] for x in lines} == {0, 10}
    again = evaluate(spec, tmp_path, progress=False)  # resume: nothing re-run
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 2
    assert again["mean_success"] == s["mean_success"]
    assert again == json.loads(json.dumps(s))  # a finished evaluation is returned as it stands, wall-clock included
    # an interrupted one: its last episode lost, the rerun adds its own time to the earlier runs'
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    (tmp_path / "episodes.jsonl").write_text(lines[0] + "\n")
    (tmp_path / "summary.json").unlink()
    before = json.loads((tmp_path / "wall.json").read_text())["wall_s"]
    resumed = evaluate(spec, tmp_path, progress=False)
    assert resumed["episodes"] == 2 and before > 0
    assert resumed["wall_s"] == pytest.approx(before + resumed["wall_s_this_run"], abs=0.11)
    with pytest.raises(ValueError, match="different evaluation"):
        evaluate(EvalSpec(policy="random", repeats=1, limit=2, planner="geometric"), tmp_path, progress=False)


def test_second_writer_on_a_folder_is_refused(tmp_path):
    import fcntl

    with open(tmp_path / ".lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another evaluation holds the folder
        with pytest.raises(RuntimeError, match="another evaluation is writing"):
            evaluate(EvalSpec(policy="baseline", repeats=1, limit=1, planner="geometric"), tmp_path, progress=False)


def test_residual_action_map_follows_the_synergy_clock():
    from multifinger.task import ResidualConfig

    r = ResidualConfig()
    t = PickPlaceTask(TaskConfig(planner="geometric", action_mode="residual"))
    try:
        t.reset(300, seed=3)
        centre = t.scene.object_state().centre_m
        # hand-computed base: palm 8 cm above the centre, clipped to [11, 20] cm; XY = the object's centre
        assert t.action_map.base_h_m == pytest.approx(min(max(centre[2] + 0.08, 0.11), 0.20))
        assert t.wrist_xy == pytest.approx((centre[0], centre[1]), abs=1e-4)  # it settles on by microns
        a = np.array([1.0, -1.0, 1.0, -1.0, 0.5, 0.0])
        t.t = 0  # descend: fingers open whatever the action, h and φ moved by the residual
        h, phi, f = t.action_to_command(a)
        assert h == pytest.approx(min(t.action_map.base_h_m + 0.03, 0.20))
        assert phi == pytest.approx(t.action_map.base_yaw_rad - 0.3)
        assert np.allclose(f, 0.0)
        t.t = r.descend_steps  # close: F = 0.2 ± 0.2; h and φ latched from the last descent step
        h, phi, f = t.action_to_command(-a)
        assert np.allclose(f, [0.0, 0.4, 0.1, 0.2])
        assert (h, phi) == pytest.approx((min(t.action_map.base_h_m + 0.03, 0.20), t.action_map.base_yaw_rad - 0.3))
        t.t = r.descend_steps + r.close_steps  # lift: h = top of the range regardless of a0
        h, phi, f = t.action_to_command(a)
        assert h == pytest.approx(0.20) and phi == pytest.approx(t.action_map.base_yaw_rad - 0.3)
        assert np.allclose(f, [0.4, 0.0, 0.3, 0.2])
        t.t = r.descend_steps - 1
        h0, phi0, f0 = t.action_to_command(np.zeros(6))  # a = 0 is the synergy
        assert (h0, phi0) == pytest.approx((t.action_map.base_h_m, t.action_map.base_yaw_rad)) and np.allclose(f0, 0.0)
        t.t = r.descend_steps
        assert np.allclose(t.action_to_command(np.zeros(6))[2], 0.2)
        with pytest.raises(ValueError, match="absolute"):
            t.command_to_action(0.15, 0.0, [0.0] * 4)
    finally:
        t.scene.close()
    with pytest.raises(ValueError, match="action_mode"):
        TaskConfig(action_mode="relative")
    with pytest.raises(ValueError, match="base_xy"):
        ResidualConfig(base_xy="camera")


def test_dotted_task_overrides_reach_nested_settings():
    from agents.evaluation import apply_overrides

    c = apply_overrides(TaskConfig(), {"action_mode": "residual", "residual.latch_pose": False,
                                       "scene.gripper.command_max_rad": 0.3})
    assert c.action_mode == "residual" and c.residual.latch_pose is False
    assert c.scene.gripper.command_max_rad == 0.3 and c.scene.gripper.command_min_rad == -0.4
    assert TaskConfig().residual.latch_pose is True  # the defaults are untouched
    with pytest.raises(ValueError, match="unknown setting 'latch' for ResidualConfig"):
        apply_overrides(TaskConfig(), {"residual.latch": True})


def test_evaluate_cli_key_values():
    from agents.cli import parse_key_values

    assert parse_key_values(["close_command_rad=0.4", "residual.latch_pose=false", "name=abc"], "--x") == {
        "close_command_rad": 0.4, "residual.latch_pose": False, "name": "abc"}
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        parse_key_values(["novalue"], "--policy-arg")
