"""semkp.scan_stats (the realism statistics) on hand-made scans with known answers, and
the `semkp.realism` CLI on a folder with a broken file."""
from __future__ import annotations

import numpy as np
import pytest

from semkp import io
from semkp.cameras import CameraLayout
from semkp.errors import SemkpError
from semkp.scan import CATTLE
from semkp.scan_stats import KeypointRoles, midline_x, scan_stats, summarize

LAYOUT = CameraLayout.default()


def two_flanks(n: int = 500):
    """Camera 3 (right lower row) sees x = 0.65, camera 7 (left lower) x = 1.05, each a
    column of n points from z -1 to 0 and y -0.5 to 1.0; keypoints: leg tops at z -0.5
    on the flanks, neck at y -0.2 and hip at y 0.7 on the midline x 0.85."""
    z = np.linspace(-1.0, 0.0, n)
    y = np.linspace(-0.5, 1.0, n)
    pts = np.concatenate([np.stack([np.full(n, 0.65), y, z], 1),
                          np.stack([np.full(n, 1.05), y, z], 1)])
    cam = np.repeat([3, 7], n)
    kp = np.array([[0.65, 0.8, -0.5], [0.65, 0.0, -0.5], [0.85, 0.7, 0.1],
                   [0.85, -0.2, 0.1], [1.05, 0.0, -0.5], [1.05, 0.8, -0.5]])
    return pts, cam, kp


def test_coverage_statistics_exact():
    pts, cam, kp = two_flanks()
    s = scan_stats(pts, cam, kp, CATTLE, LAYOUT)
    z, y = pts[:, 2], pts[:, 1]
    assert s["legtop_minus_p1z"] == pytest.approx(-0.5 - np.percentile(z, 1), abs=1e-12)
    assert s["below_legtops"] == pytest.approx(np.mean(z < -0.6))
    assert s["below_low_z"] == pytest.approx(np.mean(z < -0.75))
    assert s["ahead_of_neck"] == pytest.approx(np.mean(y < -0.4))
    assert s["behind_hip"] == pytest.approx(np.mean(y > 0.9))
    assert s["own_side"] == 1.0
    assert s["lower_z_min"] == -1.0 and s["lower_z_max"] == 0.0
    assert s["leg_left_right"] == pytest.approx(0.4)
    assert s["leg_fore_hind"] == pytest.approx(0.8)
    assert s["hip_neck"] == pytest.approx(0.9)
    assert s["legs_below_hip_neck"] == pytest.approx(0.6)
    assert s["extent"] == pytest.approx([0.4, 1.5, 1.0])
    # per camera share of its kind: 2 lower cameras of 8 hold half each
    assert s["lower_share"] == pytest.approx(1 / 8) and s["top_share"] == 0.0


def test_own_side_counts_points_across_the_midline():
    pts, cam, kp = two_flanks()
    pts[:10, 0] = 0.9            # 10 of the right camera's points beyond the midline
    s = scan_stats(pts, cam, kp, CATTLE, LAYOUT)
    assert s["own_side"] == pytest.approx(1 - 10 / 1000)


def test_midline_runs_through_the_leg_pairs_midpoints():
    roles = KeypointRoles.of(CATTLE)
    assert roles.leg_pairs == ((5, 0), (4, 1))
    kp = np.zeros((6, 3))
    kp[[1, 4], :2] = [[0.6, 0.0], [1.0, 0.0]]      # fore pair: mid-point x 0.8 at y 0
    kp[[0, 5], :2] = [[0.7, 1.0], [1.1, 1.0]]      # hind pair: mid-point x 0.9 at y 1
    assert midline_x(kp, roles, np.array([-0.5, 0.0, 0.5, 1.0])) == pytest.approx([0.75, 0.8, 0.85, 0.9])


def test_own_side_follows_a_yawed_animal():
    """Each camera also sees the back 5 cm short of the spine; the whole scan turned
    10 degrees about z: every point is still on its camera's side of the animal's
    midline, where one x for the scan would count the back's ends across it."""
    pts, cam, kp = two_flanks()
    pts[:, 0] = np.where(np.arange(len(pts)) % 2 == 0, pts[:, 0], np.where(cam == 3, 0.80, 0.90))
    a = np.radians(10.0)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    c = np.array([0.85, 0.25, 0.0])
    turn = lambda X: (X - c) @ R.T + c
    s = scan_stats(turn(pts), cam, turn(kp), CATTLE, LAYOUT)
    assert s["own_side"] == 1.0
    x_single = 0.5 * (turn(kp)[[4, 5], 0].mean() + turn(kp)[[0, 1], 0].mean())
    side = np.where(cam == 3, -1.0, 1.0)
    assert np.mean(side * (turn(pts)[:, 0] - x_single) > 0) < 0.9


def test_far_side_glimpses_and_deep_strays_are_counted():
    pts, cam, kp = two_flanks()
    n_deep = int(np.sum(pts[:, 2] < -0.9))       # both flanks run down to z -1
    # 7 of the right lower camera's points moved past the midline, 4 of them low
    moved = np.flatnonzero(cam == 3)[[0, 1, 2, 3, 300, 301, 302]]
    pts[moved, 0] = 0.95
    s = scan_stats(pts, cam, kp, CATTLE, LAYOUT)
    z_moved = pts[moved, 2]
    assert s["far_glimpses"] == np.sum(z_moved < -0.75) == 4
    assert s["below_deep"] == n_deep
    # an upper-row camera past the midline is no lower-row glimpse
    cam[moved] = 0
    assert scan_stats(pts, cam, kp, CATTLE, LAYOUT)["far_glimpses"] == 0


def test_summarize_mean_min_max():
    pts, cam, kp = two_flanks()
    a = scan_stats(pts, cam, kp, CATTLE, LAYOUT)
    kp2 = kp.copy()
    kp2[[0, 1, 4, 5], 2] = -0.4
    b = scan_stats(pts, cam, kp2, CATTLE, LAYOUT)
    s = summarize([a, b])
    assert s["n_scans"] == 2
    assert s["legtop_minus_p1z"]["max"] == pytest.approx(a["legtop_minus_p1z"] + 0.1)
    assert s["legtop_minus_p1z"]["mean"] == pytest.approx(a["legtop_minus_p1z"] + 0.05)


def test_unknown_camera_id_is_named():
    pts, cam, kp = two_flanks()
    cam[0] = 40
    with pytest.raises(SemkpError, match="camera id 40 is not in the layout"):
        LAYOUT.side(cam)


def test_realism_cli(tmp_path, capsys):
    from hydra import compose, initialize_config_dir
    from semkp.cli import CONF_DIR
    from semkp.realism import main

    pts, cam, kp = two_flanks()
    for root in (tmp_path / "a", tmp_path / "b"):
        for i in range(2):
            io.write_ply(root / io.CLOUDS / f"s{i}.ply", pts + [0, 0.01 * i, 0], camera=cam)
            io.write_annotations(root / io.ANNOTATIONS / f"s{i}.csv", kp + [0, 0.01 * i, 0])
    (tmp_path / "a" / io.CLOUDS / "broken.ply").write_bytes(b"ply\nnonsense")
    io.write_annotations(tmp_path / "a" / io.ANNOTATIONS / "broken.csv", kp)
    io.write_ply(tmp_path / "b" / io.CLOUDS / "unannotated.ply", pts, camera=cam)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("realism", overrides=[f"input={tmp_path / 'a'}",
                                            f"reference={tmp_path / 'b'}",
                                            f"out={tmp_path / 'out'}"])
    assert main(cfg) == 1                      # one bad file: reported, the rest measured
    err = capsys.readouterr().err
    assert err.count("FAILED") == 2
    assert [ln for ln in err.splitlines() if "broken.ply" in ln][0].startswith("FAILED")
    assert "unannotated.csv: no annotation" in err
    md = (tmp_path / "out" / "realism.md").read_text()
    assert "| a (2 scans) | b (2 scans) |" in md
    assert "points more than 10 cm below the mean leg-top height" in md
    assert (tmp_path / "out" / "realism.png").read_bytes()[:4] == b"\x89PNG"
