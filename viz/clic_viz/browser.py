"""Screenshots of a saved animation page in headless Chromium (tests, README picture).

Needs Debian's ``chromium`` and ``chromium-driver`` and the ``selenium`` package. Chromium runs
headless with software GL (SwiftShader), without background networking, on a throw-away
profile, and is always shut down.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from ._deps import require

__all__ = ["CHROMIUM_FLAGS", "chromium", "screenshots"]

CHROMIUM_FLAGS = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=angle",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
    "--disable-default-apps", "--disable-extensions",
)


def _find(names: Sequence[str], env: str) -> str:
    if os.environ.get(env):
        return os.environ[env]
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    raise FileNotFoundError(f"none of {list(names)} found: apt-get install chromium chromium-driver")


@contextlib.contextmanager
def chromium(width: int = 1000, height: int = 750) -> Iterator[object]:
    """A headless Chromium WebDriver, quit on exit."""
    webdriver = require("selenium.webdriver", extra="test")
    options = webdriver.ChromeOptions()
    options.binary_location = _find(["chromium", "chromium-browser"], "CLIC_CHROMIUM")
    profile = tempfile.mkdtemp(prefix="clic-chromium-")
    for flag in (*CHROMIUM_FLAGS, f"--window-size={width},{height}", f"--user-data-dir={profile}"):
        options.add_argument(flag)
    service = webdriver.ChromeService(executable_path=_find(["chromedriver"], "CLIC_CHROMEDRIVER"))
    driver = webdriver.Chrome(options=options, service=service)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def screenshots(html: str | os.PathLike[str], times: Sequence[float], out_dir: str | os.PathLike[str],
                settle: float = 1.5, timeout: float = 60.0) -> list[Path]:
    """Open a saved Meshcat page, pause its animation at each time [s], save PNGs.

    Returns the PNG paths ``out_dir/frame_<t>.png``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    url = Path(html).resolve().as_uri()
    paths = []
    with chromium() as driver:
        driver.get(url)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:  # the scene commands are replayed asynchronously
            ready = driver.execute_script(
                "return typeof viewer !== 'undefined' && viewer.animator.actions.length > 0")
            if ready:
                break
            time.sleep(0.25)
        else:
            raise TimeoutError(f"the animation in {html} did not load within {timeout} s")
        time.sleep(settle)
        for t in times:
            driver.execute_script("viewer.animator.pause(); viewer.animator.seek(arguments[0]);", t)
            time.sleep(settle)
            path = out / f"frame_{t:06.2f}.png"
            driver.save_screenshot(str(path))
            paths.append(path)
    return paths
