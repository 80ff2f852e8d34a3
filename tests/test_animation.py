"""The main job: scripts/animate.py writes a self-contained animation; a real browser shows it."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK_RGB = {  # the five-bar's URDF colours (rgba in urdf/five_bar.urdf)
    "link1": (217, 38, 38), "link2": (38, 89, 217), "link3": (38, 178, 64), "link4": (242, 153, 26),
}
ARROW_RGB = {"suppress": (221, 34, 34), "encourage": (34, 187, 68)}


@pytest.fixture(scope="module")
def saved_page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("anim") / "out.html"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "animate.py"), "--no-wait", "--save", str(out),
         "--duration", "3"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    # --no-wait stops the server at once: no URL that leads nowhere, and no Meshcat banner
    assert "http://" not in proc.stdout and "You can open the visualizer" not in proc.stdout
    assert f"wrote {out}" in proc.stdout
    return out


def test_saved_page_is_self_contained_and_holds_the_animation(saved_page):
    html = saved_page.read_text()
    assert len(html) > 100_000
    # no external network references: no src/href to http(s), no fetch of a remote URL
    refs = re.findall(r"""(?:src|href)\s*=\s*["'](https?:[^"']*)""", html)
    assert refs == []
    fetches = re.findall(r"""fetch\(\s*["']([^"']*)""", html)
    assert fetches and all(f.startswith("data:") for f in fetches)
    assert "set_animation" in html or "animation" in html


def _listening_addresses(port: int) -> list[str]:
    """Local addresses of the sockets listening on ``port`` (from /proc/net/tcp and tcp6)."""
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        rows = Path(table).read_text().splitlines()[1:] if Path(table).exists() else []
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:  # 0A = LISTEN
                if len(addr) == 8:
                    out.append(".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0)))
                else:
                    out.append("::" if int(addr, 16) == 0 else addr)
    return out


def _servers() -> list[str]:
    """The Meshcat servers started from this interpreter (clic-animate run from another
    environment on the same machine, while the tests run, is not theirs)."""
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    return [line for line in ps.splitlines()
            if "clic_viz._server_main" in line and line.startswith(sys.executable + " ")]


def test_meshcat_server_is_shut_down(saved_page):
    assert _servers() == []


def test_serving_listens_on_loopback_only_and_stops_on_interrupt(tmp_path):
    import signal
    import time

    before = len(_servers())
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "scripts" / "animate.py"), "--duration", "0.3"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        lines = []
        while not any("serving" in line for line in lines):
            line = proc.stdout.readline()
            assert line, "animate.py ended before serving"
            lines.append(line)
        url = next(line.split()[1] for line in lines if line.startswith("Meshcat: "))
        port = url.split(":")[2].split("/")[0]
        addresses = _listening_addresses(int(port))
        assert addresses and all(a == "127.0.0.1" for a in addresses), addresses
        assert len(_servers()) == before + 1
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0
    assert "stopping the Meshcat server" in out
    time.sleep(0.5)
    assert len(_servers()) == before


def test_bad_option_value_is_one_line_error():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--case", "3"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "choose from 1, 2" in proc.stderr
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--rate", "-5"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "must be > 0" in proc.stderr and "Traceback" not in proc.stderr


def _has_colour(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40, min_pixels: int = 20) -> bool:
    d = np.abs(img[:, :, :3].astype(int) - np.array(rgb)).max(axis=2)
    return int(np.sum(d < tol)) >= min_pixels


@pytest.mark.browser
@pytest.mark.skipif(shutil.which("chromium") is None or shutil.which("chromedriver") is None,
                    reason="needs Debian's chromium and chromium-driver (installed by .ci/run)")
def test_real_browser_shows_links_arrow_and_motion(saved_page, tmp_path):
    pytest.importorskip("selenium")
    import matplotlib.image as mpimg

    from clic_viz.browser import screenshots

    shots = screenshots(saved_page, [0.4, 2.6], tmp_path)
    a, b = ((mpimg.imread(s)[:, :, :3] * 255).astype(np.uint8) for s in shots)
    for name, rgb in LINK_RGB.items():
        assert _has_colour(a, rgb), f"{name} colour {rgb} not on screen"
    assert any(_has_colour(a, rgb) for rgb in ARROW_RGB.values()), "no force arrow on screen"
    moved = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 60
    assert moved.sum() > 500, "the two animation times look the same"


def test_panda_page_stays_small_with_binary_meshes(tmp_path):
    """Meshes go as binary triangles (ghosts simplified): the 3 s Panda page was 44 MB of Collada."""
    out = tmp_path / "panda.html"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--robot", "panda",
                           "--duration", "3", "--no-wait", "--save", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size <= 10_000_000, out.stat().st_size


def test_simplified_ghost_mesh_keeps_the_outline():
    from clic_viz.meshes import MeshArrays, simplified

    # a finely tessellated unit sphere
    u, v = np.meshgrid(np.linspace(0, np.pi, 60), np.linspace(0, 2 * np.pi, 120), indexing="ij")
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    idx = np.arange(60 * 120).reshape(60, 120)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    mesh = MeshArrays(pts.astype(np.float32), pts.astype(np.float32), faces.astype(np.uint32))
    small = simplified(mesh)
    assert small.faces.shape[0] < 0.5 * mesh.faces.shape[0]
    radius = np.linalg.norm(small.vertices, axis=1)
    assert np.all(radius > 0.95) and np.all(radius < 1.0 + 1e-6)  # still the sphere
    assert np.allclose(np.linalg.norm(small.normals, axis=1), 1.0, atol=1e-5)
