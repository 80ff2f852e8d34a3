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
import zipfile
from pathlib import Path

import numpy as np
import pytest

from builders import chain, write
from clic.native import kernel
from clic.sim.simulator import Result

ROOT = Path(__file__).resolve().parents[1]
RUN_SHORT = """
import warnings
from clic.scenarios.paper import paper_case; from clic.sim.run import run
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    res = run(paper_case(1), "clic", duration=0.05)
print("backend", res.params["backend"]["loop"])
for w in caught:
    print("WARNING", w.message, "@", w.filename)
"""
# the kernel file the interpreter is handed instead of the installed one
SWAP_KERNEL = """
import importlib.util as util
real = util.find_spec
def find_spec(name, *args, **kwargs):
    if name == "clic.native._kernel":
        return util.spec_from_file_location(name, {path!r})
    return real(name, *args, **kwargs)
util.find_spec = find_spec
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat_file = Path(f"/proc/{pid}/stat")
    return stat_file.exists() and stat_file.read_text().split()[2] != "Z"


def _py(code: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env={**os.environ, **(env or {})})
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {proc.stderr[-2000:]}"
    return proc


def _warnings(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in proc.stdout.splitlines() if line.startswith("WARNING")]


# -- severe 2: a kernel that cannot be loaded is refused with one warning, never mapped -------

@pytest.mark.parametrize("damage", ["truncated", "empty", "random bytes", "foreign ELF"])
def test_damaged_kernel_falls_back_with_one_warning_never_a_signal(tmp_path, damage):
    installed = Path(kernel().__file__)
    data = installed.read_bytes()
    bad = tmp_path / installed.name
    foreign = next(Path("/usr/lib").rglob("libz.so*"), None) or Path(sys.executable)
    bad.write_bytes({"truncated": data[: len(data) // 3], "empty": b"",
                     "random bytes": os.urandom(400_000),
                     "foreign ELF": foreign.read_bytes()}[damage])
    proc = _py(SWAP_KERNEL.format(path=str(bad)) + RUN_SHORT)
    assert "backend python" in proc.stdout, proc.stdout + proc.stderr
    warnings = _warnings(proc)
    assert len(warnings) == 1, proc.stdout
    why = "is damaged (not a whole library" if damage != "foreign ELF" else "does not load"
    assert why in warnings[0] and "reinstall clic" in warnings[0], warnings
    assert warnings[0].endswith("@ <string>"), "the warning must point at the user's call"
    native = _py(SWAP_KERNEL.format(path=str(bad)) + """
from clic.native import use_native
from clic.errors import NativeUnavailableError
try:
    use_native("native")
except NativeUnavailableError as exc:
    print("refused:", exc)
""")
    assert "refused: the compiled kernel" in native.stdout, native.stdout + native.stderr


def test_whole_installed_kernel_passes_the_elf_check():
    from clic.native import elf_is_whole

    assert elf_is_whole(Path(kernel().__file__))


def test_kernel_built_for_another_pin_is_refused():
    proc = _py("import pinocchio; pinocchio.__version__ = '9.9.9'\n" + RUN_SHORT)
    assert "backend python" in proc.stdout
    (warning,) = _warnings(proc)
    assert "built against pin 4.1.0 but pin 9.9.9 is installed" in warning


def test_disabled_kernel_is_one_warning():
    proc = _py(RUN_SHORT, {"CLIC_DISABLE_NATIVE": "1"})
    assert "backend python" in proc.stdout
    (warning,) = _warnings(proc)
    assert "CLIC_DISABLE_NATIVE=1" in warning


@pytest.mark.slow
def test_install_without_a_compiler_is_pure_python(tmp_path):
    """The wheel build falls back to pure Python when the kernel cannot be compiled."""
    env = {**os.environ, "CXX": str(tmp_path / "no-such-c++"), "CC": str(tmp_path / "no-such-cc")}
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(tmp_path),
                           str(ROOT)], capture_output=True, text=True, timeout=1800, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    wheels = list(tmp_path.glob("clic-*.whl"))
    assert len(wheels) == 1 and wheels[0].name.endswith("-py3-none-any.whl"), wheels
    names = zipfile.ZipFile(wheels[0]).namelist()
    assert "clic/urdf/five_bar.urdf" in names and "clic_viz/animation.py" in names
    assert not [n for n in names if n.endswith(".so")]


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


# -- severe 4: interrupted and killed batches leave nothing that claims to be complete --------

def _as_a_terminal_job() -> None:
    """SIGINT at its default in the child, as in a terminal's foreground job: pytest run as a
    background job of a non-interactive script inherits SIGINT ignored, and so would the batch."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_batch(out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "scripts/reproduce_paper.py", "--out", str(out), "--no-figures", *args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=_as_a_terminal_job)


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
@pytest.mark.parametrize("workers", ["0", "2"])
def test_ctrl_c_stops_the_batch_within_seconds(tmp_path, workers):
    out = tmp_path / "out"
    proc = _start_batch(out, "--workers", workers, "--rate", "1000", "--rate", "10000")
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
    proc = _start_batch(out, "--workers", "2", "--rate", "10000", "--case", "1")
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
    proc = _start_batch(out, "--workers", "0", "--rate", "10000", "--case", "2")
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
        from clic.scenarios.paper import paper_case; from clic.sim.run import run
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
