"""The replay opens framed on the workspace: rendered in headless Chromium
(Debian's ``chromium``; skipped with a reason where it is absent), the
desired square's green shows in the middle of a 1280×800 window."""

import matplotlib.image
import pytest
from headless_chromium import CHROMIUM, SKIP_REASON, screenshot

from drake_vio.report.replay import make_meshcat
from drake_vio.scenario import load_scenario
from drake_vio.simulate import write_results


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=SKIP_REASON)
def test_the_replay_opens_on_the_workspace(tmp_path):
    # A short lap, so that the whole square is drawn (one the controller
    # follows: with 0.6 s a side it fell back to its hold, not_engaged).
    # It drives the tilt joint at 2.4x its speed limit, which would end
    # the run limits_exceeded: this test is about the replay, so the
    # speed tolerance is raised for it.
    scenario = load_scenario(text=(
        "{duration: 4.4, trajectory: {start_s: 1.2, seconds_per_side: 0.8},"
        " limits: {speed_fraction: 3.0}}"))
    write_results(scenario, tmp_path / "run", meshcat=make_meshcat(),
                  progress=False)
    shot = tmp_path / "shot.png"
    screenshot(tmp_path / "run" / "replay.html", shot, webgl=True,
               timeout_ms=10000)
    rgb = (matplotlib.image.imread(shot)[..., :3] * 255).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    green = (g > 130) & (r < 100) & (b < 100) & (g - r > 60)  # the square
    height, width = green.shape
    middle = green[int(0.2 * height):int(0.8 * height),
                   int(0.2 * width):int(0.8 * width)]
    assert middle.sum() > 50, f"{green.sum()} green pixels, {middle.sum()} " \
        "in the middle"
