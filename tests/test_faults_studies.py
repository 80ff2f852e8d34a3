"""The fault suite of the studies (review of main at 7a00309): locking, schedulers, lazy
expansion, study files, resume rules (Ctrl-C of the process group: tests/test_study.py).

Hang-type cases (a scheduler that never answers) run the program in a subprocess with a
timeout; each test failed before the fix and passes after.
"""

from __future__ import annotations

import http.server
import os
import socket
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import pytest

from clic.errors import InvalidArgumentError, InvalidGainError, StudyError
from clic.studies.engine import Engine
from clic.studies.study import (
    MAX_RUNS,
    Study,
    StudyLock,
    StudyWarning,
    count_runs,
    expand,
    load_study,
    read_rows,
    run_study,
    scan_table,
)

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
FIXED = {"scenario": "paper1", "controller": "clic", "duration": 0.1}


def _study(**kw) -> Study:  # type: ignore[no-untyped-def]
    base = dict(name="t", fixed=dict(FIXED), grid={"gamma": [1.0, 2.0, 3.0]},
                metrics=("e_max_last2s", "u_peak"))
    base.update(kw)
    return Study(**base)


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "study.py"), *args],
                          capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def _config(tmp_path: Path, text: str = "") -> Path:
    path = tmp_path / "s.toml"
    path.write_text('[study]\nname = "s"\nmetrics = ["e_max_last2s"]\n[fixed]\nscenario = '
                    '"paper1"\nduration = 0.1\n[grid]\ngamma = [1.0, 2.0]\n' + text)
    return path


# -- one study per output folder --------------------------------------------------------------

def test_a_second_study_on_the_same_folder_is_refused_naming_the_first(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    with StudyLock(out):
        proc = _cli("--config", str(_config(tmp_path)), "--out", str(out), "--workers", "0")
    assert proc.returncode == 2, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and f"in use by another study (pid {os.getpid()} on" in lines[0], lines
    assert not (out / "runs.csv").exists()  # nothing was touched
    proc = _cli("--config", str(_config(tmp_path)), "--out", str(out), "--workers", "0")
    assert proc.returncode == 0 and len(read_rows(out / "runs.csv")) == 2  # free again


def test_a_table_with_only_its_header_is_appended_to_not_replaced(tmp_path):
    study = _study()
    path = run_study(_study(grid={"gamma": [1.0]}), tmp_path, Engine(workers=0))
    path.write_text(path.read_text().splitlines(keepends=True)[0])  # the header alone
    inode = path.stat().st_ino
    run_study(study, tmp_path, Engine(workers=0))
    assert path.stat().st_ino == inode and len(read_rows(path)) == 3


def test_concurrent_studies_on_one_folder_never_lose_or_double_rows(tmp_path):
    cfg = _config(tmp_path, "[random]\nk_p = {uniform = [1.0, 8.0]}\n").read_text()
    cfg = cfg.replace('name = "s"', 'name = "s"\nsamples = 3')
    (tmp_path / "c.toml").write_text(cfg)
    procs = [subprocess.Popen([sys.executable, str(ROOT / "scripts" / "study.py"), "--config",
                               str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"),
                               "--workers", "0", "--no-figure"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
             for _ in range(2)]
    results = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    codes = sorted(r[2] for r in results)
    assert codes in ([0, 0], [0, 2]), results  # the second waits its turn or is refused
    rows = read_rows(tmp_path / "o" / "runs.csv")
    assert len(rows) == 6 and len({r["id"] for r in rows}) == 6


# -- schedulers that are not, or have no workers: bounded and said ----------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_scheduler_address_that_is_not_one_is_refused_at_once(tmp_path):
    cfg = str(_config(tmp_path))
    for address, what in (("not a url", "is not a Dask scheduler address"),
                          ("http://127.0.0.1:8787", "is a web address"),
                          (f"tcp://127.0.0.1:{_free_port()}", "Connection refused")):
        start = time.perf_counter()
        proc = _cli("--config", cfg, "--out", str(tmp_path / "o"), "--scheduler", address)
        assert proc.returncode == 2 and what in proc.stderr, (address, proc.stderr)
        assert "Traceback" not in proc.stderr and time.perf_counter() - start < 30


def test_a_server_that_is_not_dask_does_not_hang_the_study(tmp_path):
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        start = time.perf_counter()
        proc = _cli("--config", str(_config(tmp_path)), "--out", str(tmp_path / "o"),
                    "--scheduler", f"tcp://127.0.0.1:{server.server_address[1]}")
        took = time.perf_counter() - start
    finally:
        server.shutdown()
    assert proc.returncode == 2 and "it is not a Dask scheduler" in proc.stderr, proc.stderr
    assert took < 40, took


def test_a_scheduler_without_workers_is_waited_for_boundedly(tmp_path):
    port = _free_port()
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                              "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        proc = _cli("--config", str(_config(tmp_path)), "--out", str(tmp_path / "o"),
                    "--scheduler", f"tcp://127.0.0.1:{port}", "--worker-wait", "3")
    finally:
        sched.terminate()
        sched.wait(30)
    assert proc.returncode == 2, proc.stderr
    assert "has no worker yet; waiting up to 3 s" in proc.stderr
    assert "has no worker after 3 s: start some with `dask worker" in proc.stderr


# -- expansion: lazy, counted, bounded --------------------------------------------------------

def test_a_study_is_counted_without_being_expanded():
    tracemalloc.start()
    big = _study(grid={"gamma": {"range": [0, 1000]}, "k_p": {"range": [0, 1000]}})
    first = next(expand(big))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert count_runs(big) == 10**6 and first["gamma"] == 0 and peak < 5 * 2**20, peak
    with pytest.raises(InvalidGainError, match=f"has 3e\\+09 runs, more than the {MAX_RUNS}"):
        _study(random={"rho": {"uniform": [0.1, 1.0]}}, samples=10**9)


def test_expansion_is_the_same_runs_as_before_in_the_same_order():
    s = _study(random={"k_p": {"uniform": [1.0, 8.0]}}, samples=2, seed=5)
    import numpy as np

    rng = np.random.default_rng(5)
    draws = [float(rng.uniform(1.0, 8.0)) for _ in range(2)]
    runs = list(expand(s))
    assert [(r["gamma"], r["k_p"]) for r in runs] == [(g, d) for g in (1.0, 2.0, 3.0) for d in draws]


# -- study files: every malformed entry refused with one line ---------------------------------

@pytest.mark.parametrize("text, what", [
    ('[study]\nname="x"\n[fixed]\nscenario="paper1"\n[grid]\ngamma={range=[0,10,0]}\n', "step != 0"),
    ('[study]\nname="x"\n[fixed]\nscenario="paper1"\n[grid]\ngamma={range=["a","b"]}\n', "whole numbers"),
    ('[study]\nname="x"\n[fixed]\nscenario="paper1"\n[grid]\ngamma={range=[0.0,3.0]}\n', "whole numbers"),
    ('[study]\nsamples="ten"\n[fixed]\nscenario="paper1"\n[random]\nrho={uniform=[0.1,1.0]}\n', "samples"),
    ('[study]\nsamples=2.0\n[fixed]\nscenario="paper1"\n[random]\nrho={uniform=[0.1,1.0]}\n', "samples"),
    ('[study]\nsamples=2\n[fixed]\nscenario="paper1"\n[random]\nrho={loguniform=[-1,2]}\n', "0 < lo < hi"),
    ('[study]\nsamples=2\n[fixed]\nscenario="paper1"\n[random]\nrho={uniform=[1.0]}\n', "two finite numbers"),
    ('[study]\nsamples=2\n[fixed]\nscenario="paper1"\n[random]\nrho={choice=[]}\n', "non-empty"),
    ('[study]\nsed=3\n[fixed]\nscenario="paper1"\n', "unknown keys \\['sed'\\] in \\[study\\]"),
    ('[study]\nsample=3\n[fixed]\nscenario="paper1"\n', "unknown keys \\['sample'\\]"),
    ('[study]\nmetrics=["u_peek"]\n[fixed]\nscenario="paper1"\n', "unknown metrics \\['u_peek'\\]"),
    ('[study]\nmetrics="u_peak"\n[fixed]\nscenario="paper1"\n', "metrics must be a list of names"),
    ('[fixed]\nscenario="paper1"\ntheta0_seed=3\n', "theta0_spread, which is not given"),
])
def test_malformed_study_files_are_refused(tmp_path, text, what):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(InvalidArgumentError, match=what):
        load_study(path)
    proc = _cli("--config", str(path), "--out", str(tmp_path / "o"), "--workers", "0")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr


def test_binary_and_unreadable_study_files_are_refused(tmp_path):
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00[study]\x00\x80")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path, what in ((binary, "not UTF-8 text"), (fifo, "is a FIFO, not a regular file"),
                       (Path("/dev/zero"), "is a device, not a regular file"),
                       (tmp_path, "is a folder")):
        proc = _cli("--config", str(path), "--workers", "0", timeout=60)
        assert proc.returncode == 2 and what in proc.stderr, (path, proc.stderr)


# -- resume: damaged lines dropped with one line each, and their runs done again --------------

def test_resume_drops_damaged_lines_and_reruns_them(tmp_path):
    study = _study()
    path = run_study(study, tmp_path, Engine(workers=0))
    header, *rows = path.read_text().splitlines(keepends=True)
    ok = [r for r in rows]
    nan_row = ok[1].replace(",ok,", ",ok,").split(",")
    metric = header.strip().split(",").index("e_max_last2s")
    nan_row[metric] = "nan"
    damaged = [header, ok[0],
               "garbage line with no commas\n",
               ok[0],  # a duplicate id
               ",".join(nan_row),  # an "ok" row with a NaN metric
               ok[2][:-1] + ',"an unterminated quote\n',
               ok[2][: len(ok[2]) // 2] + "\n",  # a truncated row ending in a newline
               ok[2].rstrip("\n") + ",extra,fields\n"]
    path.write_bytes("".join(damaged).encode() + b"\xff\xfe invalid utf-8\n")
    with pytest.warns(StudyWarning) as said:
        run_study(study, tmp_path, Engine(workers=0))
    reasons = [str(w.message) for w in said]
    assert len(reasons) == 7, reasons
    for what in ("fields, the header", "repeats the id", "is 'ok' with e_max_last2s = nan",
                 "not valid UTF-8"):
        assert any(what in r for r in reasons), (what, reasons)
    final = read_rows(path)
    assert sorted(r["id"] for r in final) == sorted(s["id"] for s in expand(study))
    assert path.read_text().count("\n") == 4  # the header and one line per run
    assert (tmp_path / "runs.rejected.txt").read_bytes().count(b"\n# ") + 1 == 7


def test_a_table_that_is_a_folder_is_one_line(tmp_path):
    (tmp_path / "o" / "runs.csv").mkdir(parents=True)
    proc = _cli("--config", str(_config(tmp_path)), "--out", str(tmp_path / "o"), "--workers", "0")
    assert proc.returncode == 2 and "is a folder, not a regular file" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    with pytest.raises(StudyError):
        scan_table(tmp_path / "o" / "runs.csv")


def test_a_run_refused_for_its_size_is_a_failed_row_not_an_aborted_study(tmp_path):
    study = _study(grid={"rate_hz": [1e9, 1000.0]})
    rows = read_rows(run_study(study, tmp_path, Engine(workers=0)))
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert "InvalidGainError" in rows[0]["error"] and "samples" in rows[0]["error"]


# -- the review of the change itself ------------------------------------------------------

def test_study_sizes_beyond_sys_maxsize_are_counted_and_refused():
    huge = {"range": [-9223372036854775808, 9223372036854775807]}
    with pytest.raises(InvalidGainError, match="has 1.845e\\+19 runs"):
        _study(grid={"k1": huge})
    with pytest.raises(InvalidGainError, match="has 1e\\+30 runs"):
        _study(grid={"k1": range(0, 10**30)})
    assert count_runs(_study(grid={"k1": range(10, 0, -3)})) == 4


def test_more_malformed_study_values_are_refused():
    for kw in (dict(metrics=5), dict(metrics=None), dict(metrics=True),
               dict(random={"k1": {"uniform": [0, 10**400]}}, samples=2),
               dict(random={"k1": {"uniform": ["a", 1]}}, samples=2)):
        with pytest.raises(InvalidGainError):
            _study(**kw)


def test_tables_that_are_not_study_tables_are_one_error(tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(StudyError, match="not a study table"):
        read_rows(str(other))
    assert scan_table(str(tmp_path / "missing.csv")).rows == []


def test_a_lock_file_that_is_a_folder_is_one_error(tmp_path):
    (tmp_path / ".clic-study.lock").mkdir()
    with pytest.raises(StudyError, match="cannot open the lock file"):
        run_study(_study(), tmp_path, Engine(workers=0))


def test_a_local_cluster_can_be_started_from_another_thread(tmp_path):
    errors: list[BaseException] = []

    def study() -> None:
        try:
            run_study(_study(grid={"gamma": [1.0, 2.0]}), tmp_path, Engine(workers=1))
        except BaseException as exc:  # noqa: BLE001 (handed to the test)
            errors.append(exc)

    thread = threading.Thread(target=study)
    thread.start()
    thread.join(300)
    assert not errors and len(read_rows(tmp_path / "runs.csv")) == 2, errors
