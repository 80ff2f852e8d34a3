"""The fault suite, process part: damaged kernel caches, killed compilers, interrupted batches,
unwritable outputs and helper processes that must not outlive their parent.

Everything here runs the library in a subprocess: a crash must show as a signal there (the
tests fail on one) instead of killing pytest. The compiler is replaced by a small script
(``CXX``) that copies the real kernel, fails, hangs or dies, so nothing here compiles for
minutes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from builders import chain, write
from clic.native.build import library_path
from clic.sim import Result

ROOT = Path(__file__).resolve().parents[1]
FAKE_CXX = """#!/bin/sh
# a stand-in for g++: FAKE_MODE = copy (the real kernel), fail, die (SIGKILL itself, leaving a
# child that plays cc1plus and a temporary file), hang (with such a child)
if [ "$1" = "--version" ]; then echo "fake-g++ 1.0"; exit 0; fi
out=""; prev=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
case "$FAKE_MODE" in
  copy) cp "$REAL_KERNEL" "$out" ;;
  fail) echo "kernel.cpp:1:1: error: fake compiler error" >&2; exit 1 ;;
  die) sleep 300 & echo $! > "$CHILD_PID"; echo junk > "$TMPDIR/ccFAKE.s"; kill -9 $$ ;;
  hang) sleep 300 & echo $! > "$CHILD_PID"; echo junk > "$TMPDIR/ccFAKE.s"; wait ;;
esac
"""
RUN_SHORT = """
import warnings
from clic.scenarios import paper_case, run
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    res = run(paper_case(1), "clic", duration=0.05)
print("backend", res.params["backend"])
for w in caught:
    print("WARNING", w.message)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").exists() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def _py(code: str, env: dict[str, str], timeout: float = 300, **kw) -> subprocess.CompletedProcess:  # type: ignore[no-untyped-def]
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env={**os.environ, **env}, **kw)
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {proc.stderr[-2000:]}"
    return proc


@pytest.fixture
def fake_cxx(tmp_path) -> dict[str, str]:
    """Environment for a kernel cache in tmp_path built by the fake compiler."""
    cxx = tmp_path / "fake-g++"
    cxx.write_text(FAKE_CXX)
    cxx.chmod(0o755)
    cache = tmp_path / "cache"
    return {"CXX": str(cxx), "CLIC_NATIVE_DIR": str(cache), "REAL_KERNEL": str(library_path()),
            "CHILD_PID": str(tmp_path / "child.pid"), "FAKE_MODE": "copy"}


def _kernel_in(cache: Path) -> Path:
    (lib,) = cache.glob("clic_kernel_*.so")
    return lib


# -- severe 2: a kernel that cannot be loaded is rebuilt, or refused with one warning --------

@pytest.mark.parametrize("damage", ["truncated", "empty", "random bytes", "foreign ELF"])
def test_damaged_cached_kernel_is_rebuilt_never_mapped(fake_cxx, damage):
    first = _py(RUN_SHORT, fake_cxx)
    assert "backend native" in first.stdout, first.stderr
    lib = _kernel_in(Path(fake_cxx["CLIC_NATIVE_DIR"]))
    data = lib.read_bytes()
    foreign = next(Path("/usr/lib").rglob("libz.so*"), None) or Path(sys.executable)
    lib.write_bytes({"truncated": data[: len(data) // 3], "empty": b"",
                     "random bytes": os.urandom(400_000),
                     "foreign ELF": foreign.read_bytes()}[damage])
    proc = _py(RUN_SHORT, fake_cxx)
    assert "backend native" in proc.stdout, proc.stdout + proc.stderr
    assert "is damaged (its SHA-256 does not match); rebuilding it" in proc.stderr
    assert lib.read_bytes() == data


@pytest.mark.parametrize("damage", ["truncated", "foreign ELF"])
def test_damaged_kernel_that_cannot_be_rebuilt_falls_back_with_one_warning(fake_cxx, damage):
    _py(RUN_SHORT, fake_cxx)
    lib = _kernel_in(Path(fake_cxx["CLIC_NATIVE_DIR"]))
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 3] if damage == "truncated"
                    else Path(sys.executable).read_bytes())
    env = {**fake_cxx, "FAKE_MODE": "fail"}
    proc = _py(RUN_SHORT, env)
    assert "backend python" in proc.stdout, proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("WARNING")]
    assert len(warnings) == 1 and "fake compiler error" in proc.stdout, proc.stdout
    native = _py("""
        from clic.native import use_native
        from clic.errors import NativeUnavailableError
        try:
            use_native("native")
        except NativeUnavailableError as exc:
            print("refused:", exc)
        """, env)
    assert "refused: the kernel failed to build earlier" in native.stdout, native.stdout


def test_killed_compiler_leaves_nothing_running_and_is_remembered(fake_cxx, tmp_path):
    env = {**fake_cxx, "FAKE_MODE": "die"}
    code = """
        from clic.native.build import library_path
        from clic.errors import NativeUnavailableError
        try:
            library_path()
        except NativeUnavailableError as exc:
            print("refused:", exc)
        """
    proc = _py(code, env)
    assert "the compiler was killed by SIGKILL (out of memory?" in proc.stdout, proc.stdout
    child = int((tmp_path / "child.pid").read_text())
    time.sleep(0.2)
    assert not _alive(child), "the compiler's child (cc1plus) outlived it"
    cache = Path(env["CLIC_NATIVE_DIR"])
    assert not list(cache.glob("clic-build-*")), "the compiler's temporary files are left"
    assert not list(cache.glob(".clic_kernel_*")), "the half-written library is left"
    assert len(list(cache.glob("*.failed"))) == 1
    again = _py(code, env, timeout=30)  # remembered: no second compile
    assert "failed to build earlier (compiling kernel.cpp failed: the compiler was killed" in again.stdout
    assert "CLIC_NATIVE_REBUILD=1" in again.stdout
    retry = _py("from clic.native.build import library_path; print('built', library_path())",
                {**env, "FAKE_MODE": "copy", "CLIC_NATIVE_REBUILD": "1"})
    assert "built" in retry.stdout, retry.stdout + retry.stderr
    assert not list(cache.glob("*.failed"))


def test_ctrl_c_while_compiling_stops_the_compiler_group(fake_cxx, tmp_path):
    env = {**fake_cxx, "FAKE_MODE": "hang"}
    proc = subprocess.Popen([sys.executable, "-c", "from clic.native.build import library_path;"
                             " library_path()"], cwd=ROOT, env={**os.environ, **env},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pid_file = tmp_path / "child.pid"
    deadline = time.monotonic() + 60
    while not pid_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    child = int(pid_file.read_text())
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    # an uncaught KeyboardInterrupt ends Python by SIGINT, as it should; no other signal
    assert proc.returncode in (1, -signal.SIGINT) and "KeyboardInterrupt" in err, err
    time.sleep(0.2)
    assert not _alive(child)
    cache = Path(env["CLIC_NATIVE_DIR"])
    assert not list(cache.glob("*.failed")), "an interruption is not a failed build"
    assert not list(cache.glob("clic-build-*"))


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_unusable_cache_folder_falls_back_with_one_warning(tmp_path, where):
    afile = tmp_path / "afile"
    afile.write_text("x")
    cache = afile if where == "a file" else afile / "sub"
    proc = _py(RUN_SHORT, {"CLIC_NATIVE_DIR": str(cache)})
    assert "backend python" in proc.stdout, proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("WARNING")]
    assert len(warnings) == 1 and "CLIC_NATIVE_DIR" in warnings[0], warnings
    assert "Traceback" not in proc.stderr


def _unprivileged(cmd: list[str]) -> list[str]:
    """``cmd`` run so that file permissions bind it (root ignores them: drop that power)."""
    if os.geteuid() != 0:
        return cmd
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: permissions cannot be enforced")
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search", *cmd]


@pytest.fixture
def shared_dir():  # type: ignore[no-untyped-def]
    """A folder an unprivileged child can reach (pytest's tmp_path is private to its user)."""
    folder = Path(tempfile.mkdtemp(prefix="clic-faults-"))
    folder.chmod(0o755)
    yield folder
    for sub in folder.rglob("*"):
        if sub.is_dir():
            sub.chmod(0o755)
    shutil.rmtree(folder, ignore_errors=True)


def test_read_only_empty_cache_falls_back_with_one_warning(shared_dir):
    cache = shared_dir / "ro"
    cache.mkdir(mode=0o555)
    cache.chmod(0o555)
    env = {**os.environ, "CLIC_NATIVE_DIR": str(cache)}
    proc = subprocess.run(_unprivileged([sys.executable, "-c", RUN_SHORT]), capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "backend python" in proc.stdout, proc.stdout + proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("WARNING")]
    assert len(warnings) == 1 and "cannot be written" in warnings[0], warnings


# -- severe 4: interrupted and killed batches leave nothing that claims to be complete --------

def _start_batch(out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "scripts/reproduce_paper.py", "--out", str(out), "--no-figures", *args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_runs(proc: subprocess.Popen[str], count: int, timeout: float = 300) -> list[str]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while len([x for x in lines if x.startswith("case")]) < count and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
    return lines


def _descendants(pid: int, wait: float = 5.0) -> list[int]:
    """Live processes of the process group ``pid`` (zombies aside), after up to ``wait`` s."""
    deadline = time.monotonic() + wait
    while True:
        out = subprocess.run(["ps", "-eo", "pid=,pgid=,stat="], capture_output=True, text=True).stdout
        live = [int(r.split()[0]) for r in out.splitlines()
                if int(r.split()[1]) == pid and not r.split()[2].startswith("Z")]
        if not live or time.monotonic() > deadline:
            return live
        time.sleep(0.2)


def _check_no_file_claims_completeness(out: Path, complete: bool) -> dict:  # type: ignore[type-arg]
    book = json.loads((out / "metrics.json").read_text())
    assert book["complete"] is complete
    for npz in out.glob("*.npz"):
        Result.load(npz)  # every final name is a whole file
    assert not list(out.glob(".clic-tmp-*"))
    if not complete:
        assert not (out / "report.md").exists()
        assert book["missing"] and set(book["runs"]) | set(book["missing"]) == set(book["planned"])
    return book


@pytest.mark.slow
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_stops_the_batch_within_seconds(tmp_path, jobs):
    out = tmp_path / "out"
    proc = _start_batch(out, "--jobs", jobs, "--rate", "1000", "--rate", "10000")
    _wait_for_runs(proc, 1)
    start = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole foreground group
    _, err = proc.communicate(timeout=30)
    elapsed = time.monotonic() - start
    assert elapsed < 10, f"took {elapsed:.1f} s to stop"
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("interrupted:"), err
    assert "metrics.json says complete: false" in lines[0]
    assert _descendants(proc.pid) == [], "workers outlived the batch"
    book = _check_no_file_claims_completeness(out, complete=False)
    assert book["runs"]


@pytest.mark.slow
def test_sigkill_of_a_batch_leaves_only_whole_files(tmp_path):
    out = tmp_path / "out"
    proc = _start_batch(out, "--jobs", "2", "--rate", "10000", "--case", "1")
    _wait_for_runs(proc, 1)
    time.sleep(1.0)  # the workers are mid-run and mid-write now and then
    os.kill(proc.pid, signal.SIGKILL)  # the batch alone: its workers must follow it
    proc.wait(timeout=30)
    assert _descendants(proc.pid) == [], "workers outlived a killed batch"
    book = json.loads((out / "metrics.json").read_text())
    assert book["complete"] is False
    for npz in out.glob("*.npz"):
        Result.load(npz)


@pytest.mark.slow
def test_a_new_batch_replaces_the_old_batch_files(tmp_path):
    out = tmp_path / "out"
    old = subprocess.run([sys.executable, "scripts/reproduce_paper.py", "--out", str(out),
                          "--rate", "1000", "--case", "1", "--controller", "clic", "--duration",
                          "0.5"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert old.returncode == 0, old.stderr
    first = json.loads((out / "metrics.json").read_text())
    assert first["complete"] and (out / "report.md").exists() and (out / "fig2.png").exists()
    proc = _start_batch(out, "--jobs", "1", "--rate", "10000", "--case", "2")
    _wait_for_runs(proc, 1)
    os.killpg(proc.pid, signal.SIGINT)
    proc.communicate(timeout=30)
    book = _check_no_file_claims_completeness(out, complete=False)
    assert book["batch"] != first["batch"]
    assert not (out / "fig2.png").exists()
    assert "case1_clic_1000" not in book["planned"]
    assert (out / "case1_clic_1000.npz").exists()  # the old run's data is left alone
    assert Result.load(out / "case1_clic_1000.npz").params["batch"] == first["batch"]


def test_complete_batch_says_so(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "scripts/reproduce_paper.py", "--out", str(out),
                           "--rate", "1000", "--case", "1", "--controller", "clic", "--duration",
                           "0.3", "--no-figures", "--log-every", "10"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    book = _check_no_file_claims_completeness(out, complete=True)
    assert book["missing"] == [] and book["claims"]
    res = Result.load(out / "case1_clic_1000.npz")
    assert res.t.size == 31 and res.params["ticks"] == 301 and res.params["batch"] == book["batch"]
    assert book["runs"]["case1_clic_1000"]["wall_time_s"] == res.params["wall_time_s"]


# -- every script checks its outputs before any simulation -----------------------------------

SCRIPTS = {  # the option under test gets the path
    "animate --save": (["scripts/animate.py", "--no-wait", "--duration", "0.2", "--save"], ".html"),
    "animate --plot": (["scripts/animate.py", "--no-wait", "--duration", "0.2", "--plot"], ".png"),
    "reproduce --out": (["scripts/reproduce_paper.py", "--duration", "0.2", "--rate", "1000",
                         "--case", "1", "--controller", "clic", "--out"], ""),
    "benchmark --json": (["scripts/benchmark.py", "--reps", "20", "--sim-duration", "0.05",
                          "--no-python", "--json"], ".json"),
}


# a folder is a fine --out and an existing file a fine output file: not tested as faults
UNWRITABLE = [(script, where) for script in sorted(SCRIPTS)
              for where in ("a folder", "under a file", "read-only folder", "an existing file")
              if where != ("a folder" if SCRIPTS[script][1] == "" else "an existing file")]


@pytest.mark.parametrize(("script", "where"), UNWRITABLE)
def test_scripts_refuse_unwritable_outputs_before_running(shared_dir, script, where):
    args, suffix = SCRIPTS[script]
    afile = shared_dir / "afile"
    afile.write_text("x")
    ro = shared_dir / "ro"
    ro.mkdir(mode=0o555)
    ro.chmod(0o555)
    target = {"a folder": shared_dir / f"out{suffix}", "under a file": afile / f"out{suffix}",
              "read-only folder": ro / f"out{suffix}", "an existing file": afile}[where]
    if where == "a folder":
        target.mkdir()
    proc = subprocess.run(_unprivileged([sys.executable, *args, str(target)]), cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "simulating" not in proc.stderr and "T_e" not in proc.stdout  # nothing ran


# -- meshes are checked before simulating, and only read from where they belong --------------

def test_missing_mesh_is_refused_before_simulating(tmp_path):
    path = write(tmp_path, chain(2, mesh="package://no_such_package/meshes/l1.stl"))
    proc = subprocess.run([sys.executable, "scripts/animate.py", "--robot", str(path),
                           "--no-wait", "--duration", "0.2"], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    assert "mesh 'package://no_such_package/meshes/l1.stl' does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr and "simulating" not in proc.stderr


def test_mesh_outside_the_urdf_folder_is_refused(tmp_path):
    import clic
    from clic.errors import UrdfError
    from clic_viz.scene import check_meshes, resolved_urdf

    secret = tmp_path / "secret.obj"
    secret.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    robots = tmp_path / "robots"
    robots.mkdir()
    inside = robots / "l1.obj"
    shutil.copy(secret, inside)
    ok = clic.load_robot(write(robots, chain(2, mesh="l1.obj"), "ok.urdf"))
    assert str(inside) in resolved_urdf(ok)
    rel = os.path.relpath(secret, robots)
    bad = clic.load_robot(write(robots, chain(2, mesh=rel), "bad.urdf"))
    with pytest.raises(UrdfError, match="outside the URDF's folder"):
        check_meshes(bad)
    (robots / "link.obj").symlink_to(secret)
    sneaky = clic.load_robot(write(robots, chain(2, mesh="link.obj"), "sneaky.urdf"))
    with pytest.raises(UrdfError, match="outside the URDF's folder"):
        check_meshes(sneaky)
    absolute = clic.load_robot(write(robots, chain(2, mesh=f"file://{secret}"), "abs.urdf"))
    with pytest.raises(UrdfError, match="outside"):
        check_meshes(absolute)


# -- the Meshcat server dies with the script, however the script dies -------------------------

@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP])
def test_meshcat_server_dies_with_its_parent(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "scripts/animate.py", "--duration", "0.3"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    deadline = time.monotonic() + 300
    line = ""
    while "serving" not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
    assert "serving" in line, proc.stderr.read() if proc.stderr else ""
    out = subprocess.run(["ps", "-eo", "pid=,ppid=,args="], capture_output=True, text=True).stdout
    servers = [int(r.split()[0]) for r in out.splitlines()
               if int(r.split()[1]) == proc.pid and "clic_viz._server_main" in r]
    assert len(servers) == 1
    proc.send_signal(sig)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 10
    while _alive(servers[0]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(servers[0]), "the Meshcat server outlived its parent"


def test_result_files_of_a_killed_writer_are_never_truncated(tmp_path):
    """SIGKILL in the middle of Result.save: the final name holds the old file or nothing."""
    code = f"""
        import os, signal, numpy as np
        from clic.scenarios import paper_case, run
        res = run(paper_case(1), "clic", duration=2.0)
        res.save({str(tmp_path / 'r.npz')!r})
        real = np.savez_compressed
        def dying(fh, **arrays):
            fh.write(b"PK partial")
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        np.savez_compressed = dying
        res.save({str(tmp_path / 'r.npz')!r})
        """
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL
    assert Result.load(tmp_path / "r.npz").t.size == 2001
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "r.npz"]
    assert all(name.startswith(".clic-tmp-") for name in leftovers)
    assert np.all(np.isfinite(Result.load(tmp_path / "r.npz").q))
