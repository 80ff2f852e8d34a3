"""Logged joint data for identification: reading, checking and resampling a robot's log.

A :class:`JointLog` holds t, q, dq and tau of the actuated joints (and optionally the
interaction torque tau_e), one row per sample, with the joints named. It is read from

* CSV (:func:`read_csv`): a header naming ``t`` and, per joint, ``q.<joint>``, ``dq.<joint>``
  and ``tau.<joint>`` (optionally ``tau_e.<joint>``), the URDF's joint names;
* NPZ (:func:`read_npz`): arrays ``t``, ``q``, ``dq``, ``tau`` (and ``tau_e``) and
  ``joint_names``;
* a folder of four text files with one number per line, n per sample, row-major
  (:func:`read_columns`: ``*time*``, ``*position*``, ``*velocit*``, ``*torque*``), the form of
  the Franka log of Gaz et al. (RA-L 2019);
* a ROS 1 or ROS 2 bag (:func:`read_rosbag`, the ``identify`` extra's ``rosbags``): a
  ``sensor_msgs/JointState`` topic, its joints mapped by name.

:func:`prepare` makes a real log usable: it drops repeated samples (a logger that writes the
same state twice), refuses a time that goes back, NaN or a value in the wrong units, and
resamples onto a uniform grid; :class:`Preparation` reports what it did.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidArgumentError, OptionalDependencyError, ShapeError
from ..util.arguments import positive

__all__ = ["VELOCITIES", "VELOCITY_CUTOFF", "JointLog", "Preparation", "prepare", "read_columns",
           "read_csv", "read_log", "read_npz", "read_rosbag", "velocity_from_positions"]

#: [rad] a joint position beyond this is not in radians (degrees, or encoder counts)
MAX_ANGLE = 4.0 * np.pi
#: relative tolerance (of the log's span) of "the same time" between two samples
SAME_TIME = 1e-9
#: [steps] a gap longer than this is not interpolated over: the log is cut into segments
MAX_GAP = 20
#: [samples] a segment shorter than this is dropped
MIN_SEGMENT = 100
#: the most samples a log may hold (about 2 h at 1 kHz)
MAX_SAMPLES = 10_000_000
#: where the velocity comes from: the log's, or q differentiated (zero-phase)
VELOCITIES = ("log", "position")
#: [Hz] the zero-phase low-pass (Butterworth, order 4) q goes through before it is differentiated
VELOCITY_CUTOFF = 50.0


@dataclass(frozen=True)
class JointLog:
    """A log of the actuated joints: one row per sample.

    Attributes:
        t: [s] (N,) sample times.
        q, dq, tau: (N, n) positions [rad or m], velocities, torques [N m or N].
        joint_names: the n joints, in the columns' order.
        tau_e: (N, n) interaction torque, or None (the robot moved freely).
        source: where the log came from (for the report).
        breaks: the samples that start a new segment (after a gap :func:`prepare` would not
            interpolate over): the rows of identification are built per segment.

    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64]
    joint_names: tuple[str, ...]
    tau_e: NDArray[np.float64] | None = None
    source: str = "<memory>"
    breaks: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).reshape(-1)
        object.__setattr__(self, "t", t)
        n = len(self.joint_names)
        for name in ("q", "dq", "tau", "tau_e"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim == 1 and n == 1:
                arr = arr[:, None]
            if arr.shape != (t.size, n):
                raise ShapeError(f"{self.source}: {name} has shape {arr.shape}, expected "
                                 f"({t.size}, {n}): one row per sample of t, one column per joint "
                                 f"({', '.join(self.joint_names)})")
            object.__setattr__(self, name, arr)
        if t.size < 2:
            raise ShapeError(f"{self.source}: the log has {t.size} sample(s): give at least two")
        if t.size > MAX_SAMPLES:
            raise ShapeError(f"{self.source}: {t.size} samples; clic reads up to {MAX_SAMPLES}")
        object.__setattr__(self, "breaks", tuple(sorted(int(b) for b in self.breaks
                                                        if 0 < int(b) < t.size)))

    def resampled(self, grid: NDArray[np.float64]) -> JointLog:
        """The log interpolated linearly at the times ``grid`` (one segment's)."""
        def on(x: NDArray | None) -> NDArray | None:
            return None if x is None else np.stack(
                [np.interp(grid, self.t, x[:, j]) for j in range(x.shape[1])], axis=1)

        return JointLog(grid, on(self.q), on(self.dq), on(self.tau), self.joint_names,
                        on(self.tau_e), self.source)

    def segments(self) -> list[JointLog]:
        """The log's segments (between its breaks), each uniformly sampled."""
        edges = [0, *self.breaks, self.t.size]
        return [self.part(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b - a >= 2]

    def check_finite(self) -> None:
        """Refuse NaN or inf anywhere (names the array and the first sample).

        Raises:
            InvalidArgumentError: naming the array, the sample and the fix.

        """
        for name in ("t", "q", "dq", "tau", "tau_e"):
            arr = getattr(self, name)
            if arr is None:
                continue
            bad = ~np.isfinite(arr)
            if bad.any():
                row = int(np.argwhere(bad)[0][0])
                raise InvalidArgumentError(f"{self.source}: {name} holds NaN or inf (first at "
                                           f"sample {row}, t = {self.t[row]!r}); remove or fill "
                                           "those rows")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """[s] from the first sample to the last."""
        return float(self.t[-1] - self.t[0])

    def ordered(self, joint_names: list[str]) -> JointLog:
        """The log with its columns in ``joint_names``' order (a robot's).

        Raises:
            InvalidArgumentError: if a joint of the robot is not in the log (names both lists).

        """
        missing = [j for j in joint_names if j not in self.joint_names]
        if missing:
            raise InvalidArgumentError(
                f"{self.source}: the log has no column for joints {missing}; it has "
                f"{list(self.joint_names)}. Name the columns with the URDF's joint names, or "
                "pass joint_names= in that order")
        idx = [self.joint_names.index(j) for j in joint_names]
        pick = (lambda a: None if a is None else a[:, idx])  # noqa: E731
        return JointLog(self.t, self.q[:, idx], self.dq[:, idx], self.tau[:, idx],
                        tuple(joint_names), pick(self.tau_e), self.source, self.breaks)

    def part(self, start: int, stop: int) -> JointLog:
        """Samples start..stop-1."""
        sl = slice(start, stop)
        return JointLog(self.t[sl], self.q[sl], self.dq[sl], self.tau[sl], self.joint_names,
                        None if self.tau_e is None else self.tau_e[sl], self.source,
                        tuple(b - start for b in self.breaks if start < b < stop))


@dataclass
class Preparation:
    """What :func:`prepare` did to a log (for the report)."""

    samples: int
    repeats_dropped: int
    step_min: float
    step_max: float
    step_median: float
    rate_hz: float
    resampled: int
    notes: list[str] = field(default_factory=list)

    def describe(self) -> str:
        """One paragraph."""
        return (f"{self.samples} samples, steps {1e3 * self.step_min:.2f}-"
                f"{1e3 * self.step_max:.2f} ms (median {1e3 * self.step_median:.3f} ms); "
                f"{self.repeats_dropped} repeated samples dropped "
                f"({100 * self.repeats_dropped / self.samples:.1f} %); resampled to "
                f"{self.resampled} samples at {self.rate_hz:g} Hz"
                + "".join(f"; {note}" for note in self.notes))


def _same_time(log: JointLog) -> float:
    """[s] steps at most this long do not advance (relative to the log's span, not its clock)."""
    return SAME_TIME * max(1.0, float(np.ptp(log.t)))


def _check_values(log: JointLog, lower: NDArray | None, upper: NDArray | None) -> None:
    log.check_finite()
    back = np.flatnonzero(np.diff(log.t) < -_same_time(log))
    if back.size:
        k = int(back[0])
        raise InvalidArgumentError(f"{log.source}: time goes back at sample {k + 1} "
                                   f"(t = {log.t[k]:.6g} then {log.t[k + 1]:.6g} s); sort the log "
                                   "or split it where the logger restarted")
    big = np.abs(log.q).max(axis=0) > MAX_ANGLE
    if lower is not None and upper is not None:
        span = upper - lower
        limited = np.isfinite(span) & (span > 0)  # a URDF without limits gives lower = upper
        big |= limited & ((log.q.min(axis=0) < lower - span) | (log.q.max(axis=0) > upper + span))
    if big.any():
        j = int(np.flatnonzero(big)[0])
        raise InvalidArgumentError(
            f"{log.source}: joint {log.joint_names[j]} moves over [{log.q[:, j].min():.4g}, "
            f"{log.q[:, j].max():.4g}], far outside its range: positions must be in radians "
            "(or metres), not degrees or encoder counts")


def prepare(log: JointLog, rate_hz: float | None = None, lower: NDArray | None = None,
            upper: NDArray | None = None) -> tuple[JointLog, Preparation]:
    """The log checked, without repeated samples, on a uniform grid; and what was done.

    A repeated sample is one whose time does not advance or whose q, dq and tau all equal the
    previous sample's (a logger that wrote the same state twice). The rest is resampled by
    linear interpolation onto t0 + k / rate_hz (``rate_hz`` None: the median step's rate,
    rounded to a whole Hz); a gap longer than MAX_GAP steps is not interpolated over (its
    samples would not obey the dynamics): the log is cut there into segments (``breaks``),
    and a segment shorter than MIN_SEGMENT samples is dropped.

    Raises:
        InvalidArgumentError: for NaN, a time that goes back, positions out of their range by
            more than the range itself (``lower``, ``upper``: the joint limits), or too few
            samples left.

    """
    _check_values(log, lower, upper)
    t = log.t
    same_t = np.diff(t) <= _same_time(log)
    same_x = ((np.diff(log.q, axis=0) == 0).all(axis=1) & (np.diff(log.dq, axis=0) == 0).all(axis=1)
              & (np.diff(log.tau, axis=0) == 0).all(axis=1))
    keep = np.concatenate([[True], ~(same_t | same_x)])
    if keep.sum() < 10:
        raise InvalidArgumentError(
            f"{log.source}: {int(keep.sum())} distinct samples (its times do not advance: "
            f"{t[0]!r} to {t[-1]!r} s); identification needs a log of at least a few seconds")
    pick = (lambda a: None if a is None else a[keep])  # noqa: E731
    kept = JointLog(t[keep], log.q[keep], log.dq[keep], log.tau[keep], log.joint_names,
                    pick(log.tau_e), log.source)
    steps = np.diff(kept.t)
    median = float(np.median(steps))
    rate = float(round(1.0 / median)) if rate_hz is None else positive("rate_hz", rate_hz)
    # a gap of more than MAX_GAP steps is not interpolated over: the log is cut there
    cuts = np.flatnonzero(steps > MAX_GAP / rate) + 1
    edges = [0, *cuts.tolist(), kept.t.size]
    parts: list[JointLog] = []
    dropped = 0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg = kept.part(a, b)
        grid = seg.t[0] + np.arange(int(np.floor(seg.duration * rate + 1e-9)) + 1) / rate
        if grid.size < MIN_SEGMENT:
            dropped += b - a
            continue
        parts.append(seg.resampled(grid))
    if not parts:
        raise InvalidArgumentError(f"{log.source}: no stretch of {MIN_SEGMENT} samples without "
                                   f"a gap of more than {MAX_GAP} steps")
    out = _joined(parts)
    notes = []
    if len(parts) > 1 or dropped:
        notes.append(f"cut into {len(parts)} segments at gaps longer than {MAX_GAP} steps "
                     f"(each identified on its own)"
                     + (f", {dropped} samples of too-short segments dropped" if dropped else ""))
    elif steps.max() > 1.5 / rate:
        notes.append(f"the longest gap ({1e3 * steps.max():.2f} ms) is interpolated over")
    return out, Preparation(t.size, int((~keep).sum()), float(steps.min()), float(steps.max()),
                            median, rate, out.t.size, notes)


def velocity_from_positions(log: JointLog, cutoff: float = VELOCITY_CUTOFF) -> JointLog:
    """The log with dq = d/dt of q through a zero-phase low-pass (a uniformly sampled log).

    A logged velocity is often a filtered one and lags q (a real Franka log's by about 5 ms,
    the typical sensors' 100 Hz filter by 1.6 ms); a lag biases every velocity-dependent column.
    Differentiating q through a zero-phase filter has none.
    """
    import scipy.signal

    dt = float(np.median(np.diff(log.t)))
    if cutoff >= 0.5 / dt:
        raise InvalidArgumentError(f"the velocity cut-off {cutoff} Hz is above the log's Nyquist "
                                   f"frequency ({0.5 / dt:g} Hz)")
    b, a = scipy.signal.butter(4, cutoff * 2.0 * dt)

    def one(seg: JointLog) -> JointLog:
        q = scipy.signal.filtfilt(b, a, seg.q, axis=0)
        return JointLog(seg.t, seg.q, np.gradient(q, dt, axis=0), seg.tau, seg.joint_names,
                        seg.tau_e, seg.source)

    return _joined([one(seg) for seg in log.segments()])  # never across a gap


def _joined(parts: list[JointLog]) -> JointLog:
    """The segments one after the other, each a segment of the result (its ``breaks``)."""
    first = parts[0]
    cat = (lambda name: None if getattr(first, name) is None  # noqa: E731
           else np.concatenate([getattr(p, name) for p in parts]))
    starts = np.cumsum([p.t.size for p in parts])[:-1]
    return JointLog(cat("t"), cat("q"), cat("dq"), cat("tau"), first.joint_names, cat("tau_e"),
                    first.source, tuple(int(k) for k in starts))


def read_csv(path: str | os.PathLike[str]) -> JointLog:
    """A CSV log: columns ``t``, ``q.<joint>``, ``dq.<joint>``, ``tau.<joint>`` (module docstring).

    Raises:
        InvalidArgumentError: for a missing column (names what is missing and what is there).

    """
    p = Path(path)
    with p.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise InvalidArgumentError(f"{p}: the CSV file is empty") from None
        lines = [row for row in reader if row]
    if not lines:
        raise InvalidArgumentError(f"{p}: the CSV file has a header but no data")
    ragged = [i + 2 for i, row in enumerate(lines) if len(row) != len(header)]
    if ragged:
        raise InvalidArgumentError(f"{p}: line {ragged[0]} has {len(lines[ragged[0] - 2])} "
                                   f"values, the header {len(header)} columns")
    try:
        rows = np.array([[float(x) for x in row] for row in lines], dtype=float)
    except ValueError as exc:
        raise InvalidArgumentError(f"{p}: a value is not a number ({exc})") from None
    if "t" not in header:
        raise InvalidArgumentError(f"{p}: no column 't' (the sample times [s]); the header is "
                                   f"{header}")
    joints = [h[2:] for h in header if h.startswith("q.")]
    if not joints:
        raise InvalidArgumentError(f"{p}: no column 'q.<joint>'; the header is {header}")
    col = {h: i for i, h in enumerate(header)}
    missing = [f"{k}.{j}" for j in joints for k in ("dq", "tau") if f"{k}.{j}" not in col]
    if missing:
        raise InvalidArgumentError(f"{p}: missing columns {missing} (each joint needs q., dq. "
                                   "and tau.)")
    get = (lambda k: rows[:, [col[f"{k}.{j}"] for j in joints]])  # noqa: E731
    some_e = [j for j in joints if f"tau_e.{j}" in col]
    if some_e and len(some_e) != len(joints):
        raise InvalidArgumentError(f"{p}: tau_e columns for {some_e} only: give tau_e.<joint> for "
                                   "every joint, or none")
    tau_e = get("tau_e") if some_e else None
    return JointLog(rows[:, col["t"]], get("q"), get("dq"), get("tau"), tuple(joints), tau_e,
                    str(p))


def read_npz(path: str | os.PathLike[str]) -> JointLog:
    """An NPZ log: arrays ``t``, ``q``, ``dq``, ``tau``, ``joint_names`` (optionally ``tau_e``)."""
    p = Path(path)
    with np.load(p, allow_pickle=False) as data:
        missing = [k for k in ("t", "q", "dq", "tau", "joint_names") if k not in data.files]
        if missing:
            raise InvalidArgumentError(f"{p}: the NPZ file has no {missing} (it has "
                                       f"{data.files})")
        names = tuple(str(j) for j in data["joint_names"].reshape(-1))
        return JointLog(data["t"], data["q"], data["dq"], data["tau"], names,
                        data["tau_e"] if "tau_e" in data.files else None, str(p))


def _numbers(path: Path, n: int) -> NDArray[np.float64]:
    values = np.loadtxt(path, dtype=float, ndmin=1)
    if values.size % n:
        raise InvalidArgumentError(f"{path}: {values.size} numbers is not a whole number of "
                                   f"samples of {n} joints")
    return values.reshape(-1, n)


def read_columns(folder: str | os.PathLike[str], joint_names: list[str]) -> JointLog:
    """A folder of four text files, one number per line, n per sample, row-major.

    The files are found by name: ``*time*``, ``*position*``, ``*velocit*`` and ``*torque*``
    (as in the Franka log of Gaz et al.: exciting_traj_time.txt, ...). ``joint_names``: the
    robot's joints, in the files' order.

    Raises:
        InvalidArgumentError: for a file that is not there, or files of different lengths.

    """
    d = Path(folder)
    found = {}
    for key, pattern in (("t", "*time*"), ("q", "*position*"), ("dq", "*velocit*"),
                         ("tau", "*torque*")):
        files = sorted(d.glob(pattern))
        if len(files) != 1:
            raise InvalidArgumentError(f"{d}: expected one file matching {pattern!r}, found "
                                       f"{[f.name for f in files]}")
        found[key] = files[0]
    n = len(joint_names)
    t = _numbers(found["t"], 1)[:, 0]
    q, dq, tau = (_numbers(found[k], n) for k in ("q", "dq", "tau"))
    if not (t.size == q.shape[0] == dq.shape[0] == tau.shape[0]):
        raise InvalidArgumentError(f"{d}: the files hold {t.size}, {q.shape[0]}, {dq.shape[0]} and "
                                   f"{tau.shape[0]} samples; they must hold the same")
    return JointLog(t, q, dq, tau, tuple(joint_names), None, str(d))


#: the message type a bag's joint log has
JOINT_STATE = "sensor_msgs/msg/JointState"


def _is_bag(p: Path) -> bool:
    return p.suffix.lower() == ".bag" or (p.is_dir() and (p / "metadata.yaml").is_file())


def read_rosbag(path: str | os.PathLike[str], joint_names: list[str],
                topic: str | None = None) -> JointLog:
    """A ``sensor_msgs/JointState`` topic of a ROS 1 (.bag) or ROS 2 (folder) bag.

    t is the messages' header stamp (the bag's record time where the stamps are all the same:
    a publisher that leaves them unset); each message's joints are mapped by name onto
    ``joint_names`` (the robot's), and its position, velocity and effort become q, dq, tau.
    ``topic``: the topic's name (None: the bag's only JointState topic).

    Raises:
        OptionalDependencyError: without ``rosbags`` (the ``identify`` extra).
        InvalidArgumentError: for no such topic, several JointState topics and no ``topic``, a
            message without a joint of the robot, or without velocity or effort.

    """
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise OptionalDependencyError("reading ROS bags needs rosbags: pip install -e "
                                      "\".[identify]\"") from None
    p = Path(path)
    rows: list[tuple[float, NDArray, NDArray, NDArray, float]] = []
    with AnyReader([p]) as reader:
        states = [c for c in reader.connections if c.msgtype == JOINT_STATE]
        names = sorted({c.topic for c in states})
        if topic is None:
            if len(names) != 1:
                raise InvalidArgumentError(f"{p}: {len(names)} JointState topics ({names}): "
                                           "choose one (topic=)")
            topic = names[0]
        chosen = [c for c in states if c.topic == topic]
        if not chosen:
            raise InvalidArgumentError(f"{p}: no JointState topic {topic!r}; it has {names}")
        for conn, recorded, raw in reader.messages(connections=chosen):
            msg = reader.deserialize(raw, conn.msgtype)
            have = list(msg.name)
            missing = [j for j in joint_names if j not in have]
            if missing:
                raise InvalidArgumentError(f"{p}: a message on {topic} has no joints {missing} "
                                           f"(it has {have})")
            idx = [have.index(j) for j in joint_names]
            pos, vel, eff = (np.asarray(a, dtype=float) for a in
                             (msg.position, msg.velocity, msg.effort))
            if vel.size != len(have) or eff.size != len(have):
                raise InvalidArgumentError(f"{p}: the messages on {topic} carry no velocity or "
                                           "no effort for every joint: identification needs both")
            stamp = msg.header.stamp
            rows.append((stamp.sec + 1e-9 * stamp.nanosec, pos[idx], vel[idx], eff[idx],
                         1e-9 * recorded))
    if not rows:
        raise InvalidArgumentError(f"{p}: the topic {topic} has no messages")
    stamps = np.array([r[0] for r in rows])
    if np.ptp(stamps) == 0.0:  # a publisher that leaves the header unset: the bag's times
        rows = [(r[4], *r[1:4], r[4]) for r in rows]
    rows.sort(key=lambda r: r[0])
    t = np.array([r[0] for r in rows])
    return JointLog(t - t[0], np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    np.array([r[3] for r in rows]), tuple(joint_names), None, f"{p}:{topic}")


def read_log(path: str | os.PathLike[str], joint_names: list[str] | None = None,
             topic: str | None = None) -> JointLog:
    """A log by its form: ``.csv``, ``.npz``, a ROS bag, or a folder of text files.

    ``joint_names`` names a folder's columns and a bag's joints (the robot's); CSV and NPZ
    name their own. ``topic``: a bag's JointState topic.

    Raises:
        InvalidArgumentError: for a path that is none of these.

    """
    p = Path(path).expanduser()
    if _is_bag(p):
        if joint_names is None:
            raise InvalidArgumentError(f"{p}: give the robot's joint names to map a bag's onto")
        return read_rosbag(p, joint_names, topic)
    if p.is_dir():
        if joint_names is None:
            raise InvalidArgumentError(f"{p}: a folder of text files has no joint names: give "
                                       "the robot's (joint_names=)")
        return read_columns(p, joint_names)
    if not p.is_file():
        raise InvalidArgumentError(f"log {str(p)!r} does not exist: check the path")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return read_csv(p)
    if suffix == ".npz":
        return read_npz(p)
    raise InvalidArgumentError(f"{p}: unknown log form {suffix!r}; give a .csv, a .npz, a ROS "
                               "bag or a folder of text files")
