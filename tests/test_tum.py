"""estimate.tum and truth.tum: the TUM format, and evo_ape's RMS equal to
metrics.json's over the same window."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_vio.lie import rodrigues
from drake_vio.report.tum import tum_text
from drake_vio.scenario import load_scenario
from drake_vio.simulate import write_results


def test_tum_lines_are_time_position_and_xyzw_quaternion():
    R = RotationMatrix(rodrigues(0.7, [1.0, 2.0, -0.5]))
    X = RigidTransform(R, [1.0, -2.0, 0.5])
    bad = RigidTransform(R, [np.nan, 0.0, 0.0])
    lines = tum_text([0.25, 0.5], [X, bad]).splitlines()
    assert len(lines) == 1  # the non-finite pose is left out
    values = [float(v) for v in lines[0].split()]
    assert values[:4] == [0.25, 1.0, -2.0, 0.5]
    q = R.ToQuaternion()
    np.testing.assert_allclose(values[4:], [q.x(), q.y(), q.z(), q.w()],
                               rtol=1e-11)


@pytest.mark.slow
def test_evo_ape_agrees_with_the_metrics(tmp_path):
    evo_ape = shutil.which("evo_ape")
    assert evo_ape is not None, "evo is a test dependency (pip install .[test])"
    scenario = load_scenario(name="realistic", text="duration: 6.0")
    out = tmp_path / "run"
    write_results(scenario, out, progress=False)
    metrics = json.loads((out / "metrics.json").read_text())
    start, end = metrics["tracking"]["window_s"]
    done = subprocess.run(
        [evo_ape, "tum", str(out / "truth.tum"), str(out / "estimate.tum"),
         "-r", "trans_part", "--t_start", repr(start), "--t_end", repr(end),
         "--t_max_diff", "1e-6", "--no_warnings"],
        capture_output=True, text=True, check=True)
    rmse = float(re.search(r"rmse\s+([0-9.eE+-]+)", done.stdout).group(1))
    assert rmse == pytest.approx(metrics["observer"]["rms_position_error_m"],
                                 rel=0.01)
