"""The command-line scripts, as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clic.sim.simulator import Result
from clic.studies.reproduction import FIGURES

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str, timeout: float = 1200) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


@pytest.mark.slow
def test_reproduce_paper_writes_every_file(tmp_path):
    proc = _run("scripts/reproduce_paper.py", "--duration", "2", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = ["case1_clic", "case1_clic_no_beta", "case1_adaptive", "case1_ct", "case2_clic",
             "case2_clic_no_beta", "case2_smc", "case2_robust", "case2_ct",
             "case1_clic_exact0", "case2_clic_exact0"]
    for rate in (1000, 10000):
        for name in names:
            path = tmp_path / f"{name}_{rate}.npz"
            assert path.is_file(), path
    with np.load(tmp_path / "case1_clic_1000.npz", allow_pickle=False) as data:
        for key in ("t", "q", "dq", "ddq", "u", "tau_e", "q_r", "e", "theta_hat", "theta_true"):
            assert key in data.files, key
        assert data["theta_hat"].shape == (data["t"].size, 5)  # the paper's parametrisation
    res = Result.load(tmp_path / "case2_smc_10000.npz")
    assert res.params["rate_hz"] == 10000 and res.t[-1] == pytest.approx(2.0)
    for num in FIGURES:
        assert (tmp_path / f"fig{num}.png").stat().st_size > 10_000
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["runs"]) == {f"{n}_{r}" for n in names for r in (1000, 10000)}
    assert len(metrics["claims"]) == 12  # five claims and (1') at two rates
    report = (tmp_path / "report.md").read_text()
    assert "| paper claim |" in report and "shortened to 2.0 s" in report
    assert "case1_clic_1000" in proc.stdout  # one progress line per run


def test_validate_model_prints_a_passing_table():
    proc = _run("scripts/validate_model.py", "--states", "20")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "base parameters: 6 (4 inertial + 2 friction)" in proc.stdout
    assert "paper Eq. (33)" in proc.stdout and "13/13 checks passed" in proc.stdout


def test_validate_model_bad_robot_is_a_clear_error():
    proc = _run("scripts/validate_model.py", "--robot", "no_such_robot")
    assert proc.returncode == 2 and "unknown robot" in proc.stderr and "Traceback" not in proc.stderr


def test_benchmark_smoke(tmp_path):
    out = tmp_path / "bench.json"
    proc = _run("scripts/benchmark.py", "--reps", "20", "--sim-duration", "0.05", "--json", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    for group, key in [("five_bar", "floor_median_us"), ("five_bar", "tick_median_us"),
                       ("five_bar", "tick_p99_us"), ("five_bar", "closed_form_tick_median_us"),
                       ("panda", "floor_median_us"), ("panda", "tick_median_us"),
                       ("case1_1khz", "realtime_factor"), ("case1_10khz", "realtime_factor")]:
        assert data[group][key] > 0
    for group in ("five_bar", "panda"):  # each tick's faster of two replays is no slower
        g = data[group]
        assert 0 < g["tick_fastest_median_us"] <= g["tick_median_us"]
        assert g["tick_fastest_median_us"] <= g["tick_fastest_p99_us"] <= g["tick_p99_us"]


def test_benchmark_robot_table(tmp_path):
    out = tmp_path / "robots.json"
    proc = _run("scripts/benchmark.py", "--robots", "double_pendulum", "--json", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| double_pendulum | 2 | 8 |" in proc.stdout and "| met |" in proc.stdout, proc.stdout
    row = json.loads(out.read_text())[0]
    assert row["before"]["excitation"] == "none" and row["after"]["excitation"] == "designed"
    assert row["after"]["theta_rel_error_10s"] < 0.05 < row["before"]["theta_rel_error_10s"]


@pytest.mark.parametrize("command", ["clic-validate", "clic-reproduce", "clic-bench", "clic-animate",
                                     "clic-robustness", "clic-study"])
def test_entry_points_are_installed_and_answer_help(command):
    import shutil

    exe = shutil.which(command) or str(Path(sys.executable).parent / command)
    proc = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and f"usage: {command}" in proc.stdout, proc.stderr


def test_entry_point_runs_the_program():
    import shutil

    exe = shutil.which("clic-validate") or str(Path(sys.executable).parent / "clic-validate")
    proc = subprocess.run([exe, "--states", "3"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "13/13 checks passed" in proc.stdout, proc.stderr
