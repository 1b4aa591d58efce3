"""Figures of the measurement loop: data vs fit, residual vs candidate signatures, error by stage.

Each function writes PNG files atomically (matplotlib's object API, no global state) and returns
their paths.  Time axes are symlog with the linear range set to the first ramp, so the ramp/peak
and the long holds are both readable.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ngcart.io.names import slug
from ngcart.io.results import write_atomic


def _save(fig, path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_atomic(path, buf.getvalue())


def _time_axis(ax, run):
    bps = [b for b in run.history.breakpoints if b > 0]
    lin = bps[0] if bps else run.history.t_end
    ax.set_xscale("symlog", linthresh=max(lin, 1e-9))
    ax.set_xlim(0, run.history.t_end * 1.02)
    for b in bps[:-1]:
        ax.axvline(b, color="0.8", lw=0.8, zorder=0)
    ax.grid(alpha=0.3)


def _thin(n, limit=400):
    return slice(None, None, max(1, n // limit))


def plot_fit(fit, out, prefix: str = "fit") -> list[Path]:
    """Per run: measured points, the fitted curve, and the residual / sigma below."""
    from matplotlib.figure import Figure

    paths = []
    for run, t, m, p in zip(fit.experiment.runs, fit.times, fit.measured, fit.prediction):
        fig = Figure(figsize=(7, 5.5), layout="constrained")
        ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1))
        s = _thin(t.size)
        ax.plot(t[s], m[s], "o", ms=3, mfc="none", color="C0", label="measured")
        ax.plot(t, p, "-", color="C1", label=f"fit ({', '.join(fit.effects) or 'base model'})")
        ax.set_ylabel(f"{fit.observable} [{fit.unit}]")
        ax.set_title(f"{run.name}: rms/noise = {np.sqrt(np.mean(((m - p) / fit.noise) ** 2)):.2f}")
        ax.legend(fontsize="small")
        ax2.plot(t[s], ((m - p) / fit.noise)[s], ".", ms=3, color="C0")
        ax2.axhline(0, color="k", lw=0.8)
        ax2.set_ylabel("residual / noise")
        ax2.set_xlabel("time [s]")
        for a in (ax, ax2):
            _time_axis(a, run)
        paths.append(_save(fig, Path(out) / f"{prefix}_{slug(run.name)}.png"))
    return paths


def plot_diagnosis(dx, out, top: int = 3) -> list[Path]:
    """Per run: the residual / sigma with the phases shaded and the top candidates' projected
    signatures (the change each effect would make after the fitted parameters re-adjust)."""
    from matplotlib.figure import Figure

    from ngcart.loop.phases import PHASES, phase_labels
    from ngcart.loop.stats import format_p
    fit = dx.fit
    names = PHASES[fit.experiment.test.control]
    shades = ("#fde2c8", "#dbe9f6", "#e5f2dc", "#eeeeee")
    paths = []
    for i, (run, t, m, p) in enumerate(zip(fit.experiment.runs, fit.times, fit.measured, fit.prediction)):
        fig = Figure(figsize=(7.5, 4.5), layout="constrained")
        ax = fig.add_subplot()
        lab = phase_labels(run.history, t, p)
        edges = np.concatenate(([0.0], 0.5 * (t[1:] + t[:-1]), [t[-1]]))
        seen = set()
        for k in range(len(names)):
            for j in np.flatnonzero(lab == k):
                ax.axvspan(edges[j], edges[j + 1], color=shades[k], lw=0,
                           label=None if k in seen else names[k], zorder=0)
                seen.add(k)
        r = (m - p) / fit.noise
        s = _thin(t.size)
        ax.plot(t[s], r[s], ".", ms=3, color="k", label="residual (data - fit)")
        for c in dx.candidates[:top]:
            if c.error:
                continue
            if c.feasible:
                ax.plot(t, c.signature[i] / fit.noise, "-", lw=1.6,
                        label=f"{c.rank}. {c.name} (p = {format_p(c.p_value, c.log10_p)})")
            else:
                ax.plot(t, c.signature_free[i] / fit.noise, "--", lw=1.2,
                        label=f"{c.rank}. {c.name} (wrong sign: not feasible)")
        ax.axhline(0, color="0.4", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("residual / noise")
        ax.set_title(f"{run.name}: verdict {dx.verdict}" + (f" ({dx.effect})" if dx.effect else ""))
        _time_axis(ax, run)
        ax.legend(fontsize="x-small", ncol=2)
        paths.append(_save(fig, Path(out) / f"diagnosis_{slug(run.name)}.png"))
    return paths


def plot_stages(imp, out) -> list[Path]:
    """improve: the error falling stage by stage (achieved and predicted), and the fits before/after."""
    from matplotlib.figure import Figure

    stages = imp.stages
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(len(stages))
    ach = [s.fit.rms_over_noise for s in stages]
    ax.plot(x, ach, "o-", color="C0", label="achieved")
    pred = [s.predicted for s in stages]
    px = [i for i, v in enumerate(pred) if v is not None]
    if px:
        ax.plot(px, [pred[i] for i in px], "s", mfc="none", color="C1", label="predicted by the score test")
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="noise level")
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_xticks(x, ["base"] + [s.move.name for s in stages[1:]], rotation=15, fontsize="x-small")
    held = [s.held_out.rms_over_noise if s.held_out is not None else None for s in stages]
    for bound, marker, label in ((False, "^", "held out (leave one run out)"),
                                 (True, "2", "held out: lower bound (no fits run)")):
        hx = [i for i, v in enumerate(held) if v is not None and np.isfinite(v)
              and stages[i].held_out.bound is bound]
        if hx:
            ax.plot(hx, [held[i] for i in hx], marker, mfc="none", color="C2", label=label)
    ax.set_ylabel("rms / noise")
    ax.set_title(f"improve: verdict {imp.verdict}")
    for i, s in enumerate(stages):
        mark = "" if s.accepted else " (not accepted)"
        ax.annotate(f"AIC {s.fit.aic:.0f}{mark}", (i, ach[i]), textcoords="offset points", xytext=(4, 6),
                    fontsize="x-small")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    paths = [_save(fig, Path(out) / "improve_error.png")]
    first, last = stages[0].fit, imp.final.fit
    nrun = len(first.times)
    fig = Figure(figsize=(7, 2.6 * nrun + 0.6), layout="constrained")
    axes = np.atleast_2d(fig.subplots(nrun, 2, squeeze=False))
    for i, run in enumerate(first.experiment.runs):
        t, m = first.times[i], first.measured[i]
        s = _thin(t.size)
        a, b = axes[i]
        a.plot(t[s], m[s], "o", ms=2.5, mfc="none", color="0.4", label="measured")
        a.plot(t, first.prediction[i], "-", color="C3", label="before: base")
        a.plot(t, last.prediction[i], "-", color="C2",
               label="after: " + (", ".join(last.effects) or "base"))
        a.set_ylabel(f"{first.observable} [{first.unit}]")
        a.set_title(run.name, fontsize="small")
        b.plot(t[s], ((m - first.prediction[i]) / first.noise)[s], ".", ms=2.5, color="C3", label="before")
        b.plot(t[s], ((m - last.prediction[i]) / last.noise)[s], ".", ms=2.5, color="C2", label="after")
        b.set_ylabel("residual / noise")
        for ax in (a, b):
            _time_axis(ax, run)
        if i == 0:
            a.legend(fontsize="x-small")
            b.legend(fontsize="x-small")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    paths.append(_save(fig, Path(out) / "improve_fits.png"))
    return paths


def plot_discrepancy(imp, out) -> list[Path]:
    """improve ending in "discrepancy": the final model's residual / sigma per run with its
    running mean (the shape of what no move explains) and the phases that carry it."""
    from matplotlib.figure import Figure

    from ngcart.loop.phases import PHASES, phase_labels
    fit = imp.final.fit
    names = PHASES[fit.experiment.test.control]
    nrun = len(fit.times)
    fig = Figure(figsize=(7.5, 2.6 * nrun + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrun, 1, squeeze=False)[:, 0])
    for ax, run, t, m, p in zip(axes, fit.experiment.runs, fit.times, fit.measured, fit.prediction):
        r = (m - p) / fit.noise
        w = max(3, r.size // 20) | 1
        mean = np.convolve(r, np.ones(w) / w, mode="same")
        lab = phase_labels(run.history, t, p)
        s = _thin(t.size)
        ax.plot(t[s], r[s], ".", ms=2.5, color="0.5", label="residual (data - final model)")
        ax.plot(t, mean, "-", color="C3", lw=1.8, label=f"running mean ({w} samples)")
        ax.axhline(0, color="k", lw=0.8)
        for k, name in enumerate(names):
            sel = lab == k
            if np.any(sel):
                rms = float(np.sqrt(np.mean(r[sel] ** 2)))
                ax.annotate(f"{name}: {rms:.2f}", (float(np.median(t[sel])), 0), fontsize="x-small",
                            textcoords="offset points", xytext=(0, 12), ha="center", color="C0")
        ax.set_ylabel("residual / noise")
        ax.set_title(f"{run.name}: rms/noise {np.sqrt(np.mean(r ** 2)):.2f}", fontsize="small")
        _time_axis(ax, run)
    axes[0].legend(fontsize="x-small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"discrepancy of {', '.join(fit.effects) or 'the base model'}: what no move explains",
                 fontsize="small")
    return [_save(fig, Path(out) / "improve_discrepancy.png")]
