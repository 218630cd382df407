"""The per-cell table of a compare folder (report/cell_table.py), on a
folder written here."""

import csv

from drake_vio.report.cell_table import markdown, summary

FIELDS = ("status", "tracking.engaged_at_s", "observer.attitude_converged_s",
          "observer.position_converged_s",
          "tracking.engaged_estimation_error_deg",
          "tracking.engaged_estimation_error_m",
          "observer.rms_position_error_m", "tracking.rms_position_error_m",
          "tracking.rms_attitude_error_deg", "joints.peak_speed_fraction",
          "torque.peak_demand_fraction")


def _rows(*rows):
    return [dict(zip(FIELDS, row, strict=True)) for row in rows]


def test_worst_cases_and_medians_per_cell(tmp_path):
    rows = _rows(("ok", "1.5", "1.0", "1.4", "0.1", "0.002", "0.001",
                  "0.002", "0.1", "0.3", "0.2"),
                 ("ok", "2.5", "1.2", "", "0.3", "0.004", "0.003", "0.004",
                  "0.3", "0.5", "0.4"),
                 ("not_engaged", "", "6.0", "7.0", "", "", "0.02", "", "",
                  "0.1", "0.1"))
    s = summary(rows)
    assert (s["ok"], s["n"], s["statuses"]) == (2, 3, ["not_engaged"])
    assert s["engaged_s"] == 2.5 and s["attitude_converged_s"] == 6.0
    assert abs(s["engaged_after_convergence_s"] - 1.3) < 1e-12
    # the pose: the later of attitude and position; a position that never
    # converged (row 2) counts by the attitude
    assert s["pose_converged_s"] == 7.0
    assert abs(s["engaged_after_pose_s"] - 1.3) < 1e-12
    assert abs(s["engaged_error_mm"] - 4.0) < 1e-12
    assert abs(s["estimate_rms_mm"] - 3.0) < 1e-12  # the median of 1, 3, 20
    cell = tmp_path / "cells" / "vi_hybrid__px1.0_cam30_imu200"
    cell.mkdir(parents=True)
    with open(cell / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    table = markdown(tmp_path).splitlines()
    assert len(table) == 3
    assert table[2].startswith("| px1.0_cam30_imu200 | 2/3 (not_engaged) | "
                               "2.50 | 6.00 | 1.30 | 7.00 | 1.30 |")


def test_rows_of_a_cell_are_pooled_over_folders(tmp_path):
    """Two runs of the same experiment on other seeds: one row per cell,
    its worst case over both."""
    for folder, engaged in (("a", "1.5"), ("b", "2.0")):
        cell = tmp_path / folder / "cells" / "vi_hybrid__px0.3_cam30_imu200"
        cell.mkdir(parents=True)
        with open(cell / "runs.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, FIELDS)
            writer.writeheader()
            writer.writerows(_rows(("ok", engaged, "1.0", "1.2", "0.1",
                                    "0.002", "0.001", "0.002", "0.1", "0.3",
                                    "0.2")))
    table = markdown(tmp_path / "a", tmp_path / "b").splitlines()
    assert len(table) == 3
    assert table[2].startswith("| px0.3_cam30_imu200 | 2/2 | 2.00 | 1.00 | "
                               "1.00 | 1.20 | 0.80 |")
