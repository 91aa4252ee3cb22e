import numpy as np
import torch

from multifinger.vision.labels import label_grasps
from multifinger.vision.train import augment_batch


def _block(long_axis="u"):
    d = np.full((300, 300), 0.35, np.float32)
    if long_axis == "u":
        d[135:165, 100:200] = 0.32  # 100 px along u, 30 px along v, 3 cm tall
    else:
        d[100:200, 135:165] = 0.32
    return d


def test_block_labels_are_across_the_short_side():
    lab = label_grasps(_block("u"), fx_px=616.4, table_depth_m=0.35)
    q = lab.quality > 0
    assert q.sum() > 200
    ang = np.abs(lab.angle[q])
    # closing axis along v (image angle ±90°) everywhere, within one angle step
    assert np.all(ang > np.deg2rad(75))
    # opening = 30 px + 2 x 5 mm margin (8.8 px each)
    assert np.allclose(lab.width_px[q], 30 + 2 * 0.005 * 616.4 / 0.35, atol=1.5)
    rows, cols = np.nonzero(q)
    assert 140 <= rows.min() and rows.max() <= 160  # centre third across the 30 px side
    lab2 = label_grasps(_block("v"), fx_px=616.4, table_depth_m=0.35)
    q2 = lab2.quality > 0
    assert np.all(np.abs(lab2.angle[q2]) < np.deg2rad(15))  # now closing along u


def test_labels_deterministic_and_empty_scene():
    a = label_grasps(_block(), table_depth_m=0.35)
    b = label_grasps(_block(), table_depth_m=0.35)
    assert np.array_equal(a.quality, b.quality) and np.array_equal(a.rects, b.rects)
    e = label_grasps(np.full((300, 300), 0.35, np.float32), table_depth_m=0.35)
    assert e.quality.sum() == 0 and len(e.rects) == 0


def test_too_wide_object_gets_no_label():
    d = np.full((300, 300), 0.35, np.float32)
    d[60:240, 60:240] = 0.30  # 180 px ≈ 10 cm square: wider than the 8.5 cm opening
    assert label_grasps(d, table_depth_m=0.35).quality.sum() == 0


def test_rotation_augmentation_matches_relabelling():
    """rot90 + flip of the targets equals labelling the rotated/flipped depth image."""
    d = _block("u")
    rr, cc = np.mgrid[:300, :300]
    d[(rr - 150) ** 2 / 40**2 + (cc - 210) ** 2 / 15**2 < 1] = 0.33  # break the symmetry
    lab = label_grasps(d, table_depth_m=0.35)
    q, c, s, w = (torch.from_numpy(t)[None, None] for t in lab.targets())
    x = torch.from_numpy(d)[None, None]

    for k, flip in ((1, False), (1, True), (2, True), (3, False)):
        g = torch.Generator()
        # find a seed producing (k, flip)
        for seed in range(200):
            g.manual_seed(seed)
            kk = int(torch.randint(0, 4, (1,), generator=g)); ff = bool(torch.randint(0, 2, (1,), generator=g))
            if (kk, ff) == (k, flip):
                break
        g.manual_seed(seed)
        xa, qa, ca, sa, wa = augment_batch(x, q, c, s, w, g)
        relab = label_grasps(xa[0, 0].numpy().copy(), table_depth_m=0.35)
        q2, c2, s2, _ = relab.targets()
        both = (qa[0, 0].numpy() > 0) & (q2 > 0)
        assert both.sum() > 0.8 * (q2 > 0).sum()
        a1 = 0.5 * np.arctan2(sa[0, 0].numpy()[both], ca[0, 0].numpy()[both])
        a2 = 0.5 * np.arctan2(s2[both], c2[both])
        diff = np.abs((a1 - a2 + np.pi / 2) % np.pi - np.pi / 2)
        assert np.median(diff) < np.deg2rad(12), (k, flip)
