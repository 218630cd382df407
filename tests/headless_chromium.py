"""Screenshots of a local page in headless Chromium, for the tests that
check what a user sees (the Meshcat replay, the comparison report).

Chromium runs with a fresh profile and without its background services
(sync, component updates, first-run pages), which a machine with no
network refuses. ``--virtual-time-budget`` is not used: with the WebGL
replay it hung about one start in six here (60 s, no screenshot), where
``--timeout`` (real time) finished every one of 8 in 2 s with the scene
drawn. A start that still hangs is killed and tried again, up to
``attempts`` times.
"""

import shutil
import subprocess
import tempfile

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SKIP_REASON = "needs chromium (apt-get install chromium) to render the page"

_QUIET = ["--headless=new", "--no-sandbox", "--disable-gpu",
          "--disable-quic", "--no-first-run", "--disable-sync",
          "--disable-background-networking", "--disable-component-update",
          "--disable-default-apps", "--disable-extensions"]
_WEBGL = ["--use-gl=angle", "--use-angle=swiftshader",
          "--enable-unsafe-swiftshader"]


def screenshot(page, shot, *, window="1280,800", webgl=False,
               timeout_ms=None, timeout_s=60, attempts=3):
    """Renders the file ``page`` into the PNG ``shot`` (``timeout_ms``:
    Chromium's own limit on the page load, then the screenshot)."""
    for attempt in range(attempts):
        with tempfile.TemporaryDirectory() as profile:
            command = [CHROMIUM, *_QUIET, *(_WEBGL if webgl else []),
                       f"--user-data-dir={profile}",
                       f"--window-size={window}", f"--screenshot={shot}"]
            if timeout_ms is not None:
                command.append(f"--timeout={timeout_ms}")
            command.append(page.as_uri())
            try:
                subprocess.run(command, check=True, capture_output=True,
                               timeout=timeout_s)
                return
            except subprocess.TimeoutExpired:
                if attempt == attempts - 1:
                    raise


# A layout probe: once the page has loaded, its widths as attributes of
# <html>, so that the dumped DOM says whether anything overflows.
PROBE = """<script>
addEventListener("load", () => {
  const root = document.documentElement;
  let widest = 0;
  for (const e of document.body.querySelectorAll("*")) {
    widest = Math.max(widest, e.getBoundingClientRect().right);
  }
  root.setAttribute("data-scroll-width", root.scrollWidth);
  root.setAttribute("data-client-width", root.clientWidth);
  root.setAttribute("data-widest-right", Math.ceil(widest));
});
</script>"""


def dump_dom(page, *, window="1280,900", timeout_s=60, attempts=3):
    """The DOM of the file ``page`` after its load event, as headless
    Chromium lays it out in a window of that size (text)."""
    for attempt in range(attempts):
        with tempfile.TemporaryDirectory() as profile:
            command = [CHROMIUM, *_QUIET, f"--user-data-dir={profile}",
                       f"--window-size={window}", "--dump-dom",
                       page.as_uri()]
            try:
                return subprocess.run(command, check=True,
                                      capture_output=True, text=True,
                                      timeout=timeout_s).stdout
            except subprocess.TimeoutExpired:
                if attempt == attempts - 1:
                    raise
    return ""
