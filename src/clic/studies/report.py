"""The paper's claims checked against measured metrics: claim, our number, verdict.

Each claim is evaluated per control rate from the metrics of :mod:`clic.sim.metrics`, with the
criterion written next to it, so that a reader can disagree with the criterion, not guess it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Claim", "evaluate_claims", "render_report", "run_key"]


def run_key(case: int, controller: str, rate_hz: int) -> str:
    """File stem of a run, e.g. ``case1_clic_1000``."""
    return f"case{case}_{controller}_{int(rate_hz)}"


@dataclass(frozen=True)
class Claim:
    """One row of the report."""

    claim: str
    criterion: str
    rate_hz: int
    measured: str
    holds: bool | None  # None: the runs it needs are missing


def _get(m: dict[str, dict[str, Any]], case: int, ctrl: str, rate: int) -> dict[str, Any] | None:
    return m.get(run_key(case, ctrl, rate))


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _missing(metrics: dict[str, dict[str, Any]], rate: int, runs: list[tuple[int, str]]) -> str:
    """Which runs a claim needs and the batch does not hold."""
    keys = [run_key(c, n, rate) for c, n in runs if _get(metrics, c, n, rate) is None]
    return f"not run: needs {', '.join(keys)}"


def evaluate_claims(metrics: dict[str, dict[str, Any]], rates: list[int]) -> list[Claim]:
    """Evaluate the paper's five claims for each rate present in ``metrics``."""
    out: list[Claim] = []
    for rate in rates:
        # (1) |e| converges to a neighbourhood of radius < 0.002 (Figs 2, 5)
        vals = [(c, _get(metrics, c, "clic", rate)) for c in (1, 2)]
        if all(v is not None for _, v in vals):
            meas = ", ".join(f"Case {c}: {v['e_max_last2s']:.3g}" for c, v in vals)  # type: ignore[index]
            holds = all(v["e_max_last2s"] < 0.002 for _, v in vals)  # type: ignore[index]
        else:
            meas, holds = _missing(metrics, rate, [(1, "clic"), (2, "clic")]), None
        out.append(Claim("(1) CLIC: |e| converges to a neighbourhood of radius < 0.002",
                         "max |e| over the last 2 s < 0.002 in Case 1 and Case 2", rate, meas, holds))
        vals = [(c, _get(metrics, c, "clic_exact0", rate)) for c in (1, 2)]
        if all(v is not None for _, v in vals):
            out.append(Claim(
                "(1') the same, started from the true parameters theta_hat(0) = theta",
                "max |e| over the last 2 s < 0.002 in Case 1 and Case 2", rate,
                ", ".join(f"Case {c}: {v['e_max_last2s']:.3g}" for c, v in vals),  # type: ignore[index]
                all(v["e_max_last2s"] < 0.002 for _, v in vals)))  # type: ignore[index]
        # (2) the encouragement term speeds convergence (Fig 2 vs 3, Fig 5 vs 6)
        parts, ok, missing = [], True, False
        for c in (1, 2):
            a, b = _get(metrics, c, "clic", rate), _get(metrics, c, "clic_no_beta", rate)
            if a is None or b is None:
                missing = True
                continue
            sa, sb = a["settle_0.05"], b["settle_0.05"]
            faster = (sa is not None) and (sb is None or sa < sb)
            lower = a["e_rms_transient"] < b["e_rms_transient"]
            ok &= faster and lower
            parts.append(f"Case {c}: settle(0.05) {_fmt(sa)} vs {_fmt(sb)} s "
                         f"({'earlier' if faster else 'not earlier'}), RMS[0,8] "
                         f"{a['e_rms_transient']:.3g} vs {b['e_rms_transient']:.3g} "
                         f"({'lower' if lower else 'not lower'})")
        out.append(Claim("(2) the encouragement term beta speeds convergence",
                         "with beta: earlier settling below |e| = 0.05 and lower RMS |e| on [0, 8] s",
                         rate, "; ".join([*parts, _missing(metrics, rate, [
                             (c, n) for c in (1, 2) for n in ("clic", "clic_no_beta")])])
                         if missing else "; ".join(parts), None if missing else ok))
        # (3) CLIC beats the adaptive controller in Case 1, transient and steady
        a, b = _get(metrics, 1, "clic", rate), _get(metrics, 1, "adaptive", rate)
        claim = "(3) CLIC beats adaptive [24, 25] in Case 1, transient and steady state"
        criterion = "lower RMS |e| on [0, 8] s and lower max |e| over the last 2 s"
        if a is None or b is None:
            out.append(Claim(claim, criterion, rate, _missing(metrics, rate, [(1, "clic"), (1, "adaptive")]),
                             None))
        else:
            ok = a["e_rms_transient"] < b["e_rms_transient"] and a["e_max_last2s"] < b["e_max_last2s"]
            out.append(Claim(
                claim, criterion, rate,
                f"RMS[0,8] {a['e_rms_transient']:.3g} vs {b['e_rms_transient']:.3g}; "
                f"last 2 s {a['e_max_last2s']:.3g} vs {b['e_max_last2s']:.3g}", ok))
        # (4) the sliding-mode controllers chatter and CLIC does not (Figs 7, 8 vs 5)
        c0 = _get(metrics, 2, "clic", rate)
        smc = [(n, _get(metrics, 2, n, rate)) for n in ("smc", "robust")]
        claim = "(4) sliding-mode controllers [19], [20] chatter and CLIC does not"
        criterion = ("chattering index (total variation of u per second) of each sliding-mode run "
                     "> 3x CLIC's, Case 2")
        if c0 is None or any(v is None for _, v in smc):
            out.append(Claim(claim, criterion, rate, _missing(
                metrics, rate, [(2, "clic"), (2, "smc"), (2, "robust")]), None))
        else:
            ok = all(v["chattering"] > 3 * c0["chattering"] for _, v in smc)  # type: ignore[index]
            meas = "; ".join(f"{n} {v['chattering']:.3g}" for n, v in smc)  # type: ignore[index]
            out.append(Claim(claim, criterion, rate, f"CLIC {c0['chattering']:.3g} N m/s; {meas}", ok))
        # (5) theta_hat -> theta
        vals = [(c, _get(metrics, c, "clic", rate)) for c in (1, 2)]
        if any(v is None for _, v in vals):
            out.append(Claim("(5) CLIC: theta_hat -> theta",
                             "T_e found and relative parameter error < 5 % at the end (18 s)",
                             rate, _missing(metrics, rate, [(1, "clic"), (2, "clic")]), None))
        else:
            ok = all(v["T_e"] is not None and v["theta_rel_error"] < 0.05 for _, v in vals)  # type: ignore[index]
            meas = "; ".join(
                f"Case {c}: T_e = {_fmt(v['T_e'])} s, ||theta~||/||theta|| "  # type: ignore[index]
                f"{v['theta_rel_error_start']:.3g} -> {v['theta_rel_error']:.3g}"  # type: ignore[index]
                for c, v in vals)
            out.append(Claim("(5) CLIC: theta_hat -> theta",
                             "T_e found and relative parameter error < 5 % at the end (18 s)",
                             rate, meas, ok))
    return out


def render_report(claims: list[Claim], metrics: dict[str, dict[str, Any]], notes: list[str]) -> str:
    """Markdown report: the claims table, the metrics table and notes."""
    word = {True: "**holds**", False: "**does not hold**", None: "not run"}
    lines = ["# The paper's claims against our simulations", "",
             "| paper claim | criterion | rate | our number | verdict |",
             "|---|---|---|---|---|"]
    def cell(text: str) -> str:
        return text.replace("|", "\\|")  # a bare | would end the table cell

    for c in claims:
        lines.append(f"| {cell(c.claim)} | {cell(c.criterion)} | {c.rate_hz} Hz | {cell(c.measured)} "
                     f"| {word[c.holds]} |")
    lines += ["", "## Metrics of every run", "",
              "(rel. theta error: against the plant's parameters in the controller's base; the "
              "plant is the URDF, as in the paper)", "",
              "| run | max abs e last 2 s | RMS e [0,8] s | RMS e | settle 0.05 [s] | settle 0.01 [s] "
              "| rel. theta error end | peak abs u | chattering [N m/s] | T_e [s] | wall [s] |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(metrics):
        m = metrics[key]
        lines.append(
            f"| {key} | {m['e_max_last2s']:.4g} | {m['e_rms_transient']:.4g} | {m['e_rms']:.4g} | "
            f"{_fmt(m['settle_0.05'])} | {_fmt(m['settle_0.01'])} | {m['theta_rel_error']:.3g} | "
            f"{m['u_peak']:.3g} | {m['chattering']:.3g} | {_fmt(m['T_e'])} | "
            f"{m.get('wall_time_s', float('nan')):.1f} |")
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"
