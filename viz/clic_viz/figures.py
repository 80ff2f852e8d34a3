"""Paper-style figures of a run: impedance error, torques, parameter estimates vs truth."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from clic.sim.simulator import Result
from clic.util.files import write_with

from ._deps import require

__all__ = ["excitation_figure", "paper_figure", "robustness_figure", "study_figure"]

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink")


def paper_figure(result: Result, path: str | os.PathLike[str], title: str | None = None) -> Path:
    """Write a PNG in the style of the paper's Figs 2-8 and return its path.

    Panels: (a) impedance error e(1..n) (5) with the paper's 0.002 band, (b) control torques
    u, (c) parameter estimates theta_hat (solid) against the true theta (dashed), with T_e
    marked when the controller found one.
    """
    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    t, e, u, th = result.t, result.e, result.u, result.theta_hat
    names = result.params.get("parameter_names") or [f"theta{k + 1}" for k in range(th.shape[1])]
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    ax = axes[0]
    for i in range(e.shape[1]):
        ax.plot(t, e[:, i], color=_COLORS[i % 7], lw=1.0, label=f"e({i + 1})")
    ax.axhspan(-0.002, 0.002, color="0.85", zorder=0, label="|e| < 0.002")
    lim = max(0.05, 1.1 * float(np.max(np.abs(e[t >= min(4.0, t[-1] / 2)]))))
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("impedance error e [N m]")
    ax.legend(loc="upper right", ncol=3, fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1]
    for i in range(u.shape[1]):
        ax.plot(t, u[:, i], color=_COLORS[i % 7], lw=0.8, label=f"u{i + 1}")
    ax.set_ylabel("control torque u [N m]")
    ax.legend(loc="upper right", ncol=3, fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[2]
    # the plant's truth at every tick (a payload moves it; a file of schema 1 holds one vector)
    truth = result.series.get("theta_plant", np.broadcast_to(result.theta_true, th.shape))
    for k in range(th.shape[1]):
        c = _COLORS[k % 7]
        ax.plot(t, th[:, k], color=c, lw=1.2, label=f"{names[k]}")
        if truth.shape == th.shape:
            ax.plot(t, truth[:, k], color=c, ls="--", lw=0.8)
    if result.T_e is not None:
        for a in axes:
            a.axvline(result.T_e, color="k", ls=":", lw=1.0)
        # the label sits just above the top panel, where no legend can cover it
        axes[0].text(result.T_e, 1.01, "T_e", transform=axes[0].get_xaxis_transform(),
                     ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("estimates (solid) / truth (dashed)")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", ncol=5, fontsize=7)
    ax.grid(alpha=0.3)
    p = result.params
    fig.suptitle(title or f"{p.get('scenario', '')} {p.get('controller')} at {p.get('rate_hz')} Hz")
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))  # atomic
    finally:
        plt.close(fig)


def excitation_figure(before: Result, after: Result, path: str | os.PathLike[str],
                      rho: float | None = None, title: str | None = None) -> Path:
    """Write a PNG of what a designed excitation does and return its path.

    Panels: (a) the desired joint paths q_d of ``after`` (the designed motion fading in,
    then blended into the task), (b) lambda_min(Q(t)) of the excitation window for both runs
    on a log scale, with each T_e (and the threshold ``rho``), (c) the relative parameter
    error of both runs.
    """
    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True, constrained_layout=True)
    ax = axes[0]
    for i in range(after.q_d.shape[1]):
        ax.plot(after.t, after.q_d[:, i], color=_COLORS[i % 7], lw=1.0, label=f"q_d{i + 1}")
    ax.set_ylabel("designed excitation, then the task: q_d [rad]")
    ax.legend(loc="upper right", ncol=4, fontsize=8)
    ax.grid(alpha=0.3)
    for res, label, color in ((before, "task alone, paper's k_p", "tab:gray"),
                              (after, "designed excitation, rate-set k_p", "tab:blue")):
        lam = np.maximum(res.lambda_min, 1e-12)
        axes[1].semilogy(res.t, lam, color=color, lw=1.2, label=label)
        axes[2].semilogy(res.t, res.theta_error, color=color, lw=1.2, label=label)
        if res.T_e is not None:
            for a in axes[1:]:
                a.axvline(res.T_e, color=color, ls=":", lw=1.0)
    if rho:
        axes[1].axhline(rho, color="k", ls="--", lw=0.8, label=f"rho = {rho:g}")
    axes[1].set_ylabel("lambda_min(Q) of the window")
    axes[1].legend(loc="lower right", fontsize=8)
    axes[1].grid(alpha=0.3, which="both")
    axes[2].set_ylabel("relative parameter error (vs the plant)")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(loc="lower left", fontsize=8)
    axes[2].grid(alpha=0.3, which="both")
    fig.suptitle(title or f"{after.params.get('scenario', '')}: designed excitation")
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))  # atomic
    finally:
        plt.close(fig)


def robustness_figure(rows: list[dict], path: str | os.PathLike[str]) -> Path:
    """Write the robustness study's figure (clic.studies.robustness) and return its path.

    Panels: max |e| over the last 2 s of paper1 per factor and controller (log scale, a cross
    where the run diverged), and five_bar_wall's and panda_surface's steady-state normal-force
    error.
    """
    from clic.studies.robustness import summary_arrays

    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    panels = [("tracking", "e_max_last2s", "paper1: max |e|, last 2 s [N m]"),
              ("contact", "force_error_ss", "five_bar_wall: steady-state force error [N]"),
              ("panda", "force_error_ss", "panda_surface: steady-state force error [N]")]
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 11), constrained_layout=True)
    for ax, (table, key, label) in zip(axes, panels, strict=True):
        factors, ctrls, values = summary_arrays(rows, table, key)
        if not factors:  # a study run without that table
            ax.set_visible(False)
            continue
        width = 0.8 / max(len(ctrls), 1)
        x = np.arange(len(factors))
        floor = np.nanmin(values[values > 0]) / 3 if np.any(values > 0) else 1e-3
        for j, c in enumerate(ctrls):
            v = values[:, j]
            ok = np.isfinite(v)
            ax.bar(x[ok] + (j - (len(ctrls) - 1) / 2) * width, np.maximum(v[ok], floor), width,
                   color=_COLORS[j % 7], label=c)
            bad = ~ok
            ax.plot(x[bad] + (j - (len(ctrls) - 1) / 2) * width, np.full(bad.sum(), floor * 1.5),
                    "x", color=_COLORS[j % 7], ms=8)
        ax.set_yscale("log")
        ax.set_xticks(x, factors, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8, ncol=len(ctrls))
    fig.suptitle("Robustness with the paper's gains, panda_surface's its own (x: the run diverged)")
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))
    finally:
        plt.close(fig)


def study_figure(study, rows: list[dict], path: str | os.PathLike[str]) -> Path:  # type: ignore[no-untyped-def]
    """Write a study's figure (clic.studies.study) and return its path.

    One row of panels per axis (seed axes left out): the distribution of each metric per value
    (box plots, log scale; successful runs only) and the success rate; an axis with more than
    12 values is binned by quartiles.
    """
    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    # a seed is not a setting to read a trend from: its axis is left out
    axes_names = [a for a in study.axes if not a.endswith("_seed")] or ["scenario"]
    metrics = list(study.metrics)
    fig, grid = plt.subplots(len(axes_names), len(metrics) + 1, squeeze=False,
                             figsize=(3.2 * (len(metrics) + 1), 2.6 * len(axes_names)),
                             constrained_layout=True)
    for i, axis in enumerate(axes_names):
        raw = [r.get(axis, "") for r in rows]
        values = list(dict.fromkeys(raw))
        if len(values) > 12:  # continuous: quartile bins
            x = np.array([float(v) for v in raw])
            edges = np.quantile(x, [0, 0.25, 0.5, 0.75, 1.0])
            labels = [f"{edges[k]:.3g}-{edges[k + 1]:.3g}" for k in range(4)]
            key = [labels[min(int(np.searchsorted(edges, xi, side="right")) - 1, 3)] for xi in x]
            values = labels
        else:
            key = raw
        for j, m in enumerate(metrics):
            ax = grid[i][j]
            data = [[float(r[m]) for r, k in zip(rows, key, strict=True) if k == v
                     and r["status"] == "ok" and r.get(m) not in ("", None) and float(r[m]) > 0]
                    for v in values]
            ax.boxplot([d if d else [np.nan] for d in data], tick_labels=[str(v) for v in values])
            ax.set_yscale("log")
            if m == "e_max_last2s":  # the paper's claim (1): |e| < 0.002 in steady state
                ax.axhline(0.002, color="tab:red", ls="--", lw=0.8)
                ax.text(0.02, 0.002, "claim (1)", color="tab:red", fontsize=7, va="bottom",
                        transform=ax.get_yaxis_transform())
            ax.set_title(m, fontsize=9)
            ax.set_xlabel(axis, fontsize=8)
            ax.tick_params(axis="x", labelsize=7, rotation=30)
            ax.grid(alpha=0.3, axis="y")
        ax = grid[i][-1]
        rate = [np.mean([r["status"] == "ok" for r, k in zip(rows, key, strict=True) if k == v])
                for v in values]
        ax.bar(range(len(values)), rate, color="tab:green")
        ax.set_xticks(range(len(values)), [str(v) for v in values], fontsize=7, rotation=30)
        ax.set_ylim(0, 1.05)
        ax.set_title("success rate", fontsize=9)
        ax.set_xlabel(axis, fontsize=8)
    fig.suptitle(f"study {study.name}: {len(rows)} runs")
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=55))
    finally:
        plt.close(fig)


def identification_figure(t: np.ndarray, measured: np.ndarray, predicted: dict[str, np.ndarray],
                          joint_names: list[str], path: str | os.PathLike[str]) -> Path:
    """Measured against predicted torque per joint on held-out data (clic.cli.identify).

    ``measured``: (N, n) the filtered measured torque; ``predicted``: model name -> (N, n).
    """
    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    n = len(joint_names)
    cols = 2 if n > 3 else 1
    rows_ = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows_, cols, figsize=(11, 2.2 * rows_ + 0.8), sharex=True,
                             constrained_layout=True, squeeze=False)
    for j, ax in enumerate(axes.flat):
        if j >= n:
            ax.set_visible(False)
            continue
        ax.plot(t, measured[:, j], color="black", lw=1.6, label="measured")
        for k, (name, tau) in enumerate(predicted.items()):
            ax.plot(t, tau[:, j], color=_COLORS[k % 7], lw=0.9, label=name)
        ax.set_ylabel(f"{joint_names[j]} [N m]", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes.flat[0].legend(fontsize=7, ncol=2)
    fig.suptitle("Held-out torque: measured (filtered) against the identified models")
    try:
        return write_with(path, lambda tmp: fig.savefig(tmp, dpi=90))
    finally:
        plt.close(fig)
