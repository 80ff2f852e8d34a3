"""Studies on Dask: expansion, resume, failures, a killed worker, Dask against serial."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from clic.errors import InvalidArgumentError
from clic.studies.engine import Engine
from clic.studies.study import Study, expand, load_study, read_rows, run_study

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]


def _study(**kw) -> Study:  # type: ignore[no-untyped-def]
    base = dict(name="t", fixed={"scenario": "paper1", "controller": "clic", "duration": 0.3},
                grid={"gamma": [1.0, 2.0, 4.0]}, random={"k_p": {"uniform": [1.0, 8.0]}},
                samples=2, seed=5, metrics=("e_max_last2s", "u_peak"))
    base.update(kw)
    return Study(**base)


def _table(path: Path) -> dict[str, dict[str, str]]:
    """The rows by id, without the wall time (the only column that depends on the machine)."""
    return {r["id"]: {k: v for k, v in r.items() if k != "wall_s"} for r in read_rows(path)}


def test_expansion_is_deterministic_and_ids_are_the_settings():
    a, b = list(expand(_study())), list(expand(_study()))
    assert a == b and len(a) == 6
    assert len({r["id"] for r in a}) == 6
    c = list(expand(_study(seed=6)))  # other draws, other ids
    assert {r["id"] for r in c}.isdisjoint({r["id"] for r in a})
    assert all(1.0 <= r["k_p"] <= 8.0 for r in a)


def test_a_study_file_is_read_and_bad_ones_refused(tmp_path):
    good = tmp_path / "s.toml"
    good.write_text('[study]\nname = "x"\nsamples = 3\n[fixed]\nscenario = "paper1"\n'
                    '[grid]\ngamma = [1, 2]\n[random]\nrho = {loguniform = [0.001, 0.1]}\n')
    s = load_study(good)
    assert s.name == "x" and len(list(expand(s))) == 6
    bad = tmp_path / "b.toml"
    bad.write_text('[fixed]\nscenario = "paper1"\n[grid]\ngama = [1, 2]\n')
    with pytest.raises(InvalidArgumentError, match="unknown setting 'gama'"):
        load_study(bad)
    for cfg in (ROOT / "docs" / "studies").glob("*.toml"):  # the shipped studies parse
        assert list(expand(load_study(cfg)))


def test_resume_skips_finished_runs_and_a_failure_is_a_row(tmp_path):
    # k2 = 2000 at 100 Hz diverges (the guard stops it); the paper's k2 = 2 does not
    study = _study(grid={"k2": [2.0, 2000.0]}, random={}, samples=0,
                   fixed={"scenario": "paper1", "controller": "clic", "duration": 0.3,
                          "rate_hz": 100})
    path = run_study(study, tmp_path, Engine(workers=0))
    rows = read_rows(path)
    assert len(rows) == 2
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and "diverged" in failed[0]["error"] and failed[0]["k2"] == "2000.0"
    before = path.read_text()
    seen = []
    run_study(study, tmp_path, Engine(workers=0), progress=lambda s: seen.append((s.done, s.skipped)))
    assert path.read_text() == before and seen[-1] == (0, 2)  # nothing re-run
    # an interrupted write (a truncated last line) is dropped and that run done again
    path.write_text(before[:-5])
    run_study(study, tmp_path, Engine(workers=0))
    assert _table(path).keys() == {r["id"] for r in rows}


def test_dask_gives_the_serial_table(tmp_path):
    study = _study()
    serial = run_study(study, tmp_path / "serial", Engine(workers=0))
    dask = run_study(study, tmp_path / "dask", Engine(workers=2))
    assert _table(serial) == _table(dask)


def test_a_killed_worker_loses_no_run(tmp_path):
    from distributed import Client, LocalCluster

    study = _study(grid={"gamma": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]},
                   fixed={"scenario": "paper1", "controller": "clic", "duration": 1.5})
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)
        victim = next(iter(pids.values()))
        killed = threading.Event()

        def kill_after_first(state) -> None:  # type: ignore[no-untyped-def]
            if state.done >= 2 and not killed.is_set():
                killed.set()
                os.kill(victim, signal.SIGKILL)

        start = time.perf_counter()
        path = run_study(study, tmp_path, Engine(client=client), progress=kill_after_first)
        assert killed.is_set()
        rows = read_rows(path)
        assert time.perf_counter() - start < 300
    assert len(rows) == 16 and {r["id"] for r in rows} == {s["id"] for s in expand(study)}
    assert all(r["status"] == "ok" for r in rows)


def _script(*args: str, **kw) -> subprocess.CompletedProcess:  # type: ignore[no-untyped-def]
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "study.py"), *args],
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL,
                          **kw)


def test_the_study_script_writes_table_summary_and_figure(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[study]\nname = "cli"\nmetrics = ["e_max_last2s"]\n[fixed]\n'
                   'scenario = "paper1"\nduration = 0.2\n[grid]\ngamma = [1.0, 2.0]\n')
    proc = _script("--config", str(cfg), "--out", str(tmp_path / "o"), "--workers", "0")
    assert proc.returncode == 0, proc.stderr
    assert len(read_rows(tmp_path / "o" / "runs.csv")) == 2
    assert "# Study cli: 2 runs" in (tmp_path / "o" / "summary.md").read_text()
    assert (tmp_path / "o" / "study.png").stat().st_size > 1000
    bad = tmp_path / "bad.toml"
    bad.write_text('[fixed]\nscenario = "nowhere"\n')
    proc = _script("--config", str(bad), "--out", str(tmp_path / "b"), "--workers", "0")
    assert proc.returncode == 0  # an unknown scenario is a failed row, the study goes on
    assert read_rows(tmp_path / "b" / "runs.csv")[0]["status"] == "failed"
    proc = _script("--config", str(tmp_path / "missing.toml"), "--workers", "0")
    assert proc.returncode == 2 and "cannot read the study" in proc.stderr


@pytest.mark.parametrize("group", [False, True])
def test_ctrl_c_cancels_a_local_cluster_cleanly(tmp_path, group):
    """Ctrl-C to the study, and to its whole process group as a terminal sends it: one line."""
    cfg = tmp_path / "s.toml"
    cfg.write_text('[study]\nname = "long"\n[fixed]\nscenario = "paper1"\nduration = 5.0\n'
                   '[grid]\ngamma = {range = [1, 40]}\n')
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "study.py"), "--config",
                             str(cfg), "--out", str(tmp_path / "o"), "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=group,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout is not None
    line = proc.stdout.readline()  # "Dask: 2 workers, ..." once the cluster is up
    assert line.startswith("Dask: 2 workers"), line
    time.sleep(3)
    import psutil  # a dependency of distributed

    helpers = psutil.Process(proc.pid).children(recursive=True)  # the cluster's processes
    assert helpers
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert [x for x in err.splitlines() if x.strip()] == ["interrupted"], err[-3000:]
    rows = read_rows(tmp_path / "o" / "runs.csv")
    assert 0 < len(rows) < 39  # what finished is kept, the rest is not run
    _, alive = psutil.wait_procs(helpers, timeout=30)
    assert not alive, f"Dask processes outlived the study: {alive}"
