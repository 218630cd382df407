"""The replay opens framed on the workspace: rendered in headless Chromium
(Debian's ``chromium``; skipped with a reason where it is absent), the
desired square's green shows in the middle of a 1280×800 window."""

import shutil
import subprocess

import matplotlib.image
import pytest

from drake_vio.report.replay import make_meshcat
from drake_vio.scenario import load_scenario
from drake_vio.simulate import write_results

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (apt-get "
                    "install chromium) to render the replay")
def test_the_replay_opens_on_the_workspace(tmp_path):
    # A short lap, so that the whole square is drawn.
    scenario = load_scenario(text=(
        "{duration: 3.0, trajectory: {start_s: 0.2, seconds_per_side: 0.6}}"))
    write_results(scenario, tmp_path / "run", meshcat=make_meshcat(),
                  progress=False)
    shot = tmp_path / "shot.png"
    subprocess.run(
        [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu",
         "--use-gl=angle", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--window-size=1280,800",
         "--virtual-time-budget=15000", f"--screenshot={shot}",
         (tmp_path / "run" / "replay.html").as_uri()],
        check=True, capture_output=True, timeout=180)
    rgb = (matplotlib.image.imread(shot)[..., :3] * 255).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    green = (g > 130) & (r < 100) & (b < 100) & (g - r > 60)  # the square
    height, width = green.shape
    middle = green[int(0.2 * height):int(0.8 * height),
                   int(0.2 * width):int(0.8 * width)]
    assert middle.sum() > 50, f"{green.sum()} green pixels, {middle.sum()} " \
        "in the middle"
