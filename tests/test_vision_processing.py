import numpy as np
import pytest

from multifinger.vision.processing import (
    crop_window, find_grasp_peaks, inpaint_missing, normalise_depth, postprocess_maps, preprocess_depth, validate_depth,
)


def test_inpaint_fills_hole_with_neighbour_values():
    d = np.full((40, 40), 0.5, np.float32)
    d[:, 20:] = 0.7
    d[5:9, 5:9] = np.nan  # hole inside the 0.5 region
    d[30:33, 30:33] = 0.0  # zero = missing too, inside the 0.7 region
    out, n = inpaint_missing(d)
    assert n == 16 + 9
    assert np.allclose(out[5:9, 5:9], 0.5, atol=1e-3)
    assert np.allclose(out[30:33, 30:33], 0.7, atol=1e-3)
    assert np.isfinite(out).all()


def test_inpaint_noop_without_missing_pixels():
    d = np.random.default_rng(0).uniform(0.3, 0.4, (20, 20)).astype(np.float32)
    out, n = inpaint_missing(d)
    assert n == 0 and np.array_equal(out, d)


def test_normalise_subtracts_mean_and_clips():
    d = np.zeros((4, 4), np.float32)
    d[0, 0] = 16.0  # mean = 1
    out = normalise_depth(d)
    assert out[0, 0] == 1.0  # 15 clipped
    assert np.allclose(out[1:, :], -1.0)  # -1 exactly
    d2 = np.array([[0.3, 0.5]], np.float32)
    assert np.allclose(normalise_depth(d2), [[-0.1, 0.1]])


def test_crop_centre_and_given_pixel():
    img = np.arange(480 * 640, dtype=np.float32).reshape(480, 640) + 1
    c = preprocess_depth(img)
    assert (c.u0, c.v0) == (170, 90) and c.net_input.shape == (300, 300)
    assert c.depth_m[0, 0] == img[90, 170]
    assert crop_window((480, 640), 300, (600.0, 20.0)) == (340, 0)  # clamped inside
    assert crop_window((480, 640), 300, (320.0, 240.0)) == (170, 90)


def test_bad_depth_inputs():
    with pytest.raises(ValueError, match="2-D"):
        validate_depth(np.zeros((2, 480, 640), np.float32))
    with pytest.raises(TypeError, match="uint16"):
        validate_depth(np.zeros((480, 640), np.uint16))
    with pytest.raises(ValueError, match="no valid pixels"):
        validate_depth(np.full((480, 640), np.nan, np.float32))
    with pytest.raises(ValueError, match="smaller than"):
        preprocess_depth(np.ones((200, 640), np.float32))
    with pytest.raises(TypeError, match="numpy"):
        validate_depth([[1.0]])


def test_angle_decode_from_cos_sin():
    theta = np.array([[0.3, -1.2, 1.5, -0.7]], np.float32)
    q, ang, w = postprocess_maps(np.ones_like(theta), np.cos(2 * theta), np.sin(2 * theta), np.full_like(theta, 0.5), blur=False)
    assert np.allclose(ang, theta, atol=1e-6)
    assert np.allclose(w, 75.0)


def _bump(shape, r, c, a, s=3.0):
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    return a * np.exp(-((rr - r) ** 2 + (cc - c) ** 2) / (2 * s * s))


def test_peaks_in_order_with_min_distance():
    q = np.zeros((300, 300), np.float32)
    q += _bump(q.shape, 100, 100, 0.9) + _bump(q.shape, 200, 150, 0.7) + _bump(q.shape, 60, 240, 0.5)
    q += _bump(q.shape, 110, 108, 0.6)  # within 20 px of the best peak: suppressed
    q += _bump(q.shape, 250, 60, 0.15)  # below threshold
    peaks = find_grasp_peaks(q, k=5)
    assert peaks == [(100, 100), (200, 150), (60, 240)]
    assert find_grasp_peaks(q, k=2) == [(100, 100), (200, 150)]


def test_empty_map_gives_no_peaks():
    assert find_grasp_peaks(np.zeros((300, 300), np.float32), k=5) == []
    assert find_grasp_peaks(np.full((300, 300), 0.1, np.float32), k=5) == []
