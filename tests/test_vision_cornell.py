import cv2
import numpy as np
import pytest

from multifinger.vision.cornell import read_depth, read_grasp_rectangles, read_pcd_depth


def test_rectangles(tmp_path):
    p = tmp_path / "pcd0100cpos.txt"
    # rect 1: axis-aligned, closing along +x, length 40, width 20, centre (120, 210)
    # rect 2: NaN -> skipped; rect 3: closing edge pointing up in the image (angle +90 deg -> wrapped -90)
    p.write_text("100 200\n140 200\n140 220\n100 220\n"
                 "NaN 1\n2 3\n4 5\n6 7\n"
                 "50 80\n50 50\n60 50\n60 80\n")
    rects = read_grasp_rectangles(p)
    assert len(rects) == 2
    r = rects[0]
    assert r.centre_xy == (120.0, 210.0) and r.length == 40 and r.width == 20 and r.angle == 0.0
    assert np.isclose(abs(rects[1].angle), np.pi / 2) and rects[1].length == 30 and rects[1].width == 10
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2\n3 4\n5 6\n")
    with pytest.raises(ValueError, match="multiple of 4"):
        read_grasp_rectangles(bad)


def test_depth_tiff(tmp_path):
    d = np.random.default_rng(0).uniform(0.5, 0.7, (48, 64)).astype(np.float32)
    p = tmp_path / "pcd0100d.tiff"
    assert cv2.imwrite(str(p), d)
    assert np.array_equal(read_depth(p), d)


def test_pcd_text(tmp_path):
    p = tmp_path / "pcd0100.txt"
    header = ("# .PCD v.7 - Point Cloud Data file format\nVERSION .7\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\n"
              "TYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n")
    p.write_text(header + "3 0 4 4.2e6 5\n0 0 2 4.2e6 13\n")
    d = read_pcd_depth(p, shape=(4, 4))  # index = row * width + col
    assert d.shape == (4, 4)
    assert d[1, 1] == 5.0  # range of (3, 0, 4)
    assert d[3, 1] == 2.0
    assert (d == 0).sum() == 14
    assert read_pcd_depth(p, shape=(4, 4), mode="z")[1, 1] == 4.0
    with pytest.raises(ValueError, match="index out of range"):
        read_pcd_depth(p, shape=(2, 2))
