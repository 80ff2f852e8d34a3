"""Every script in examples/ runs as a user runs it, and prints what its docstring promises."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from clic.native import available

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# what each example's output must show (a regular expression per line it prints)
EXPECT = {
    "five_bar_clic.py": [r"^clic +max \|e\| over the last 2 s 0\.01\d\d N m", r"^adaptive "],
    "own_urdf.py": [r"^double_pendulum: 2 joints", r"^  ok  ", r"^CLIC: T_e 2\.0 s"],
    "wall_with_sensors.py": [r"^ideal +clic +force error", r"^sensors +clic_no_beta +force error"],
    "payload_relearning.py": [r"^paper \(frozen\) +re-armed at \[-\]",
                              r"^relearn r\* = 0\.05 +re-armed at \[5\.\d+\]"],
    "study_toml.py": [r"^ +1 +4\.0 +\d+\.\d+ +\d+\.\d+%$"],
    "python_vs_compiled.py": [r"^max difference in q: \d\.\de-1[0-9]"],
}


def test_every_example_is_tested() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(EXPECT)


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_example_runs(name: str, tmp_path: Path) -> None:
    if name == "python_vs_compiled.py" and not available():
        pytest.skip("the compiled kernel is not built here")
    done = subprocess.run([sys.executable, str(EXAMPLES / name)], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    for pattern in EXPECT[name]:
        assert re.search(pattern, done.stdout, re.MULTILINE), (pattern, done.stdout)


def _python_block(page: Path, heading: str) -> str:
    text = page.read_text(encoding="utf-8")
    match = re.search(rf"## {re.escape(heading)}\n\n```python\n(.*?)```", text, re.S)
    assert match, f"{page.name} has no Python block under '## {heading}'"
    return match.group(1)


@pytest.mark.parametrize(("page", "heading"), [
    ("README.md", "From Python"), ("docs/robots.md", "The model from Python"),
    pytest.param("docs/mujoco.md", "From Python", marks=pytest.mark.skipif(
        importlib.util.find_spec("mujoco") is None, reason="the mujoco extra is not installed"))])
def test_the_documented_python_runs(page: str, heading: str, tmp_path: Path) -> None:
    """The README's, the robot page's and the MuJoCo page's Python examples run as printed (in
    a fresh folder)."""
    code = _python_block(EXAMPLES.parent / page, heading)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
