"""A page as a person sees it, through headless Chromium (the Debian package ``chromium``,
which scripts/setup.sh installs): the DOM after its scripts ran, and a screenshot."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from grasp_bench.errors import MissingDependencyError

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def chromium() -> str:
    """The browser's executable, or a MissingDependencyError saying how to install it."""
    for name in _NAMES:
        found = shutil.which(name)
        if found:
            return found
    raise MissingDependencyError("no Chromium found (chromium, google-chrome); install the "
                                 "Debian package: apt-get install chromium, or run "
                                 "scripts/setup.sh")


def _run(page: Path, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--no-first-run", "--disable-extensions", f"--user-data-dir={profile}",
             *args, Path(page).resolve().as_uri()],
            capture_output=True, text=True, timeout=timeout, check=True)


def rendered_dom(page: str | Path, budget_ms: int = 5000, width: int = 1366,
                 height: int = 768) -> str:
    """The page's DOM as serialised HTML once it has loaded and its scripts have run, laid
    out in a ``width`` x ``height`` pixel window (a laptop's screen by default), so that a
    script of the page can measure what a reader would see."""
    return _run(Path(page), f"--window-size={width},{height}",
                f"--virtual-time-budget={budget_ms}", "--dump-dom").stdout


def screenshot(page: str | Path, png: str | Path, width: int = 1440, height: int = 900
               ) -> Path:
    """A PNG of the page's first ``width`` x ``height`` pixels (a laptop's screen by
    default, as ``docs/leaderboard.png`` shows it)."""
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    _run(Path(page), f"--window-size={width},{height}", f"--screenshot={png}")
    if not png.is_file():
        raise MissingDependencyError(f"Chromium wrote no screenshot to {png}")
    return png
