"""semkp.report.compare: differences between cells against the seed spread, on hand-made
values whose Welch statistics are worked out here."""
import math
from pathlib import Path

import pytest

from semkp.report.compare import TABLE_I_PAIRS, Difference, difference, table_differences
from semkp.report.jobs import CELL_KEY, Job


def test_welch_on_hand_made_seeds():
    d = difference([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    # both variances 1, n 3: t = 3 / sqrt(1/3 + 1/3) = 3.674, Welch df = 4 -> two-sided p = 0.0213
    assert d.delta == pytest.approx(3.0)
    assert d.p == pytest.approx(0.02131, abs=2e-5)
    assert d.verdict == "exceeds the seed spread" and not d.ranges_overlap


def test_a_shift_smaller_than_the_spread_is_within_it():
    d = difference([1.0, 2.0, 3.0], [1.5, 2.5, 3.5])
    # t = 0.5 / 0.8165 = 0.612, df 4 -> p = 0.573
    assert d.p == pytest.approx(0.5734, abs=1e-3)
    assert d.verdict == "within the seed spread" and d.ranges_overlap


def test_one_seed_has_no_spread_to_compare_with():
    d = difference([5.0], [6.0, 6.1])
    assert d.p is None and d.verdict == "one seed" and d.delta == pytest.approx(1.05)


def test_equal_seeds_without_spread():
    assert Difference((2.0, 2.0), (3.0, 3.0)).p == 0.0
    assert math.isnan(Difference((2.0, 2.0), (2.0, 2.0)).p)
    assert difference([], [1.0]) is None


def _job(num, cell, rmse, backbone="pointnet2", status="ok"):
    return Job(dir=Path(f"/x/{num}"), num=num, overrides=[], config={"seed": num},
               choices={"backbone": backbone, CELL_KEY: cell}, status=status,
               final={"test/kp_rmse": rmse})


def test_table_of_differences_per_backbone_and_pair():
    jobs = [_job(i, "none_50", v) for i, v in enumerate([1.0, 2.0, 3.0])] + \
           [_job(3 + i, "all_50", v) for i, v in enumerate([4.0, 5.0, 6.0])] + \
           [_job(9, "all_50", 99.0, status="failed")]          # a failed job counts for nothing
    text = table_differences(jobs, TABLE_I_PAIRS, "test/kp_rmse", unit="cm")
    rows = [ln for ln in text.splitlines() if ln.startswith("| PointNet++")]
    assert rows == ["| PointNet++ | augmentation, short schedule (all_50 - none_50) | 2.00 ± 1.00 (n=3) | "
                    "5.00 ± 1.00 (n=3) | +3.00 | 0.021 | no | exceeds the seed spread |"]
    assert table_differences(jobs, TABLE_I_PAIRS[1:], "test/kp_rmse") == ""   # no pair has both cells


def test_a_partly_done_cell_names_its_failed_running_and_unstarted_seeds():
    from semkp.report.cells import cell_text
    jobs = [_job(0, "all_150", 6.0), _job(1, "all_150", 0.0, status="incomplete"),
            _job(2, "all_150", 0.0, status="missing"), _job(3, "all_150", 0.0, status="failed")]
    assert cell_text(jobs, "test/kp_rmse") == "6.00 (1 of 4 FAILED, 1 of 4 incomplete, 1 of 4 not run)"
    assert cell_text(jobs[:1] + jobs[3:], "test/kp_rmse") == "6.00 (1 of 2 FAILED)"
    assert cell_text(jobs[2:3], "test/kp_rmse") == "MISSING"
    assert cell_text(jobs[1:3], "test/kp_rmse") == "INCOMPLETE"       # still running: not FAILED
    assert cell_text(jobs[1:], "test/kp_rmse") == "FAILED"
