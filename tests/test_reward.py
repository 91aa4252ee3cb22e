"""Tests of multifinger.reward (paper Eq. 9) against hand-computed values."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from multifinger.reward import RewardConfig, RewardTerms, paper_reward, reward_terms

CENTRE = np.array([0.1, -0.2, 0.05])
DIRECTIONS = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


def _tips_at(distance_m: float) -> np.ndarray:
    return CENTRE + distance_m * DIRECTIONS


def test_defaults_are_the_papers() -> None:
    cfg = RewardConfig()
    assert (cfg.w1, cfg.w2, cfg.w3) == (5.0, 1.0, 20.0)
    assert cfg.threshold_height_m == 0.02 and cfg.final_height_m == 0.20
    assert cfg.clip_lift is False


def test_tips_on_centre_no_lift() -> None:
    assert paper_reward(_tips_at(0.0), CENTRE, 0.0) == pytest.approx(20.0, abs=1e-12)


def test_tips_at_ten_centimetres() -> None:
    assert paper_reward(_tips_at(0.1), CENTRE, 0.0) == pytest.approx(4 * 5 * math.exp(-0.1), rel=1e-12)


def test_mixed_distances_sum_per_finger() -> None:
    tips = CENTRE + np.array([[0.03, 0.04, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.2], [-0.1, 0, 0]])
    expected = 5 * (math.exp(-0.05) + 1.0 + math.exp(-0.2) + math.exp(-0.1))
    assert paper_reward(tips, CENTRE, 0.0) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("dh", "lift"),
    [
        (-0.05, 0.0),  # object pushed down: below threshold
        (0.0, 0.0),
        (0.019, 0.0),  # just below h_t: delta_h = 0
        (0.02, 0.0),  # at h_t: delta_h = 1 but the bracket is 0
        (0.11, 20 * 0.5**2),  # half-way: 5
        (0.2, 20.0),  # at h_f: w3
        (0.38, 20 * 2.0**2),  # above h_f, not clipped by default: 80
    ],
)
def test_lift_term(dh: float, lift: float) -> None:
    terms = reward_terms(_tips_at(0.0), CENTRE, dh)
    assert isinstance(terms, RewardTerms)
    assert terms.proximity == pytest.approx(20.0, abs=1e-12)
    assert terms.lift == pytest.approx(lift, abs=1e-12)
    assert terms.total == pytest.approx(20.0 + lift, abs=1e-12)
    assert paper_reward(_tips_at(0.0), CENTRE, dh) == pytest.approx(terms.total, abs=1e-12)


def test_clip_lift_option() -> None:
    cfg = RewardConfig(clip_lift=True)
    assert reward_terms(_tips_at(0.0), CENTRE, 0.38, cfg).lift == pytest.approx(20.0)
    assert reward_terms(_tips_at(0.0), CENTRE, 0.2, cfg).lift == pytest.approx(20.0)
    assert reward_terms(_tips_at(0.0), CENTRE, 0.11, cfg).lift == pytest.approx(5.0)
    assert reward_terms(_tips_at(0.0), CENTRE, 0.01, cfg).lift == 0.0


def test_monotonicity() -> None:
    distances = np.linspace(0.0, 0.5, 26)
    rewards = [paper_reward(_tips_at(d), CENTRE, 0.0) for d in distances]
    assert all(r1 > r2 for r1, r2 in zip(rewards, rewards[1:]))
    heights = np.linspace(0.02, 0.4, 39)
    lifts = [paper_reward(_tips_at(0.05), CENTRE, h) for h in heights]
    assert all(l2 > l1 for l1, l2 in zip(lifts, lifts[1:]))
    clipped = [paper_reward(_tips_at(0.05), CENTRE, h, RewardConfig(clip_lift=True)) for h in heights]
    assert all(l2 >= l1 for l1, l2 in zip(clipped, clipped[1:]))


def test_any_number_of_fingers_and_custom_weights() -> None:
    cfg = RewardConfig(w1=2.0, w2=10.0, w3=1.0, threshold_height_m=0.0, final_height_m=0.1)
    tips = CENTRE + np.array([[0.1, 0.0, 0.0]])
    expected = 2.0 * math.exp(-1.0) + 1.0 * (0.05 / 0.1) ** 2
    assert paper_reward(tips, CENTRE, 0.05, cfg) == pytest.approx(expected, rel=1e-12)
    # h_t = 0: delta_h = 1 already at dh = 0, with a zero bracket.
    assert reward_terms(tips, CENTRE, 0.0, cfg).lift == 0.0


def test_accepts_numpy_scalar_and_lists() -> None:
    r = paper_reward(_tips_at(0.1).tolist(), CENTRE.tolist(), np.float32(0.11))
    assert isinstance(r, float)
    assert r == pytest.approx(20 * math.exp(-0.1) + 20 * ((float(np.float32(0.11)) - 0.02) / 0.18) ** 2)


def test_config_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        RewardConfig().w1 = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"w1": math.nan}, "w1 must be finite"),
        ({"w3": math.inf}, "w3 must be finite"),
        ({"w2": -0.1}, "w2 must be >= 0"),
        ({"threshold_height_m": -0.01}, r"h_t\) must be >= 0"),
        ({"final_height_m": 0.02}, r"h_f\) > .*h_t"),
        ({"threshold_height_m": 0.3}, r"h_f=0\.2, h_t=0\.3"),
        ({"final_height_m": math.nan}, "final_height_m must be finite"),
        ({"w1": "5"}, "w1 must be a real number"),
        ({"clip_lift": 1}, "clip_lift must be a bool"),
    ],
)
def test_config_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RewardConfig(**kwargs)


@pytest.mark.parametrize(
    ("tips", "centre", "dh", "match"),
    [
        (np.zeros((4, 2)), CENTRE, 0.0, r"tip_positions_m .*\(F, 3\).*\(4, 2\)"),
        (np.zeros(3), CENTRE, 0.0, r"tip_positions_m .*\(3,\)"),
        (np.zeros((0, 3)), CENTRE, 0.0, r"F >= 1.*\(0, 3\)"),
        (np.zeros((4, 3)), np.zeros((1, 3)), 0.0, r"object_centre_m .*\(3,\).*\(1, 3\)"),
        (np.full((4, 3), np.nan), CENTRE, 0.0, "tip_positions_m must be finite"),
        (np.zeros((4, 3)), np.array([0.0, np.inf, 0.0]), 0.0, "object_centre_m must be finite"),
        (np.zeros((4, 3)), CENTRE, math.nan, "lift_height_m must be finite"),
        (np.zeros((4, 3)), CENTRE, np.array([0.1, 0.2]), "lift_height_m must be a real scalar"),
        (np.zeros((4, 3)), CENTRE, "0.1", "lift_height_m must be a real scalar"),
    ],
)
def test_input_errors(tips, centre, dh, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        paper_reward(tips, centre, dh)


def test_bad_config_type() -> None:
    with pytest.raises(ValueError, match="config must be a RewardConfig"):
        reward_terms(_tips_at(0.0), CENTRE, 0.0, config={"w1": 5.0})  # type: ignore[arg-type]
