"""The mesh's own error as a rival explanation of every move of a diagnosis.

A fit on a coarse resolution leaves the discretisation error F_h(theta) - F(theta) in its
residual; what the fitted parameters do not absorb is smooth, and a score test reading the
residual as white noise of the stated sigma can take it for an effect (third-party data below
the fit mesh's error: docs/febio_control.md).  So before a move is named, the diagnosis scores
"refine the resolution" as one more move:

    e_h  = F_fine(theta_hat) - F_coarse(theta_hat)   (the finer resolution: maxh/2 --
           indentation hf/2 -- or twice the layers of a confined column, and rtol/10)
         = e_space + e_time,  to first order in both errors:
    e_space = F(mesh/2; the fit's time steps) - F_coarse   (a replay of the fit's grids)
    e_time  = F(the fit's mesh; rtol/10) - F_coarse       (an adaptive run)
           (the cross term, the change of the time error with the mesh, is of second order);
           on a 2D mesh the two solves cost about half of one at mesh/2 and rtol/10 (the
           indenter's withdrawals take ~3.5x the steps at rtol/10, and each step ~5x the work
           at hf/2), and the report names which part dominates (refine the mesh or the time
           tolerance); a confined column (layers doubled: twice the unknowns, a step's work
           small beside the step count) is solved once at both (SPLIT_UNKNOWNS)
    r_h  = (I - J J^+) e_h / sigma                   (J: the fit's weighted Jacobian, as in the
                                                      score test: what the parameters absorb)
    LM_h = ||r_h||^2 / c                              the chi^2 the refinement could remove
    LM_refine = (2 lambda g - lambda^2 ||r_h||^2) / c,  g = r_h^T r_perp,
           lambda = clip(g / ||r_h||^2, 0, LAMBDA_MAX)
           the linearised chi^2 drop of the pseudo-move F_coarse + lambda e_h on these data
           (lambda = 1: the finer mesh; the score test of ngcart.loop.stats with one column,
           its step bounded: the coarse mesh's whole error is e_h / (1 - 2^-p) <= 2 e_h for a
           convergence order p >= 1 under halving, so a larger step is not the mesh's)

c: the AR(1) variance inflation of r_h under the lag-1 correlation of the residual the
pseudo-move would leave (ngcart.loop.serial, as for the moves).  Both are in the units of the
moves' statistics LM.  When the rule's statistic >= COMPETITIVE * LM_best (the rule by which
improve refits a competing move) the best move does not beat the mesh's error clearly and the
diagnosis names no effect: verdict "resolution" (re-run finer).

The rule's statistic is LM_refine (``rule="score"``, the default): on data of a real tissue
the mesh error is in the residual, r^T r_h ~ ||r_h||^2, and the two agree; on data that do not
carry it -- synthesised on the fit's own mesh, as the hidden-effect cases are -- LM_h would
still block a weak true effect whenever the mesh is coarse for the noise, LM_refine is at most
chi^2_1 noise (and the bound on lambda keeps a large effect whose signature happens to lie
along a tiny e_h from being read as the mesh's).  ``rule="potential"`` uses LM_h (what the
mesh could explain, whatever the data).  Also reported: the chi^2 the refinement itself (lambda = 1) removes from these data, 2 r_h^T r_perp -
||r_h||^2, and the best move's statistic with r_h projected out too.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ngcart.io.errors import SolverError
from ngcart.loop.serial import inflation, lag1_runs
from ngcart.loop.stats import project_out

#: the best move must have a statistic above the mesh's / COMPETITIVE to be named (improve.COMPETITIVE)
COMPETITIVE = 0.5
#: which statistic of the mesh error the rule compares with the best move's (module doc)
RULES = ("score", "potential")
#: the largest step of the pseudo-move along e_h (Richardson, order >= 1: module doc)
LAMBDA_MAX = 2.0
#: the finer resolution: element size / layers by this factor, time tolerance by TIME_FACTOR
SPACE_FACTOR = 2
TIME_FACTOR = 10.0
#: the check solves e_space and e_time apart when the finer mesh has at least this many times
#: the unknowns (with s the step-count ratio of rtol/10, c the work ratio of a step, the split
#: costs s + c against c s: it pays when (c - 1)(s - 1) > 1, i.e. for a 2D mesh halved)
SPLIT_UNKNOWNS = 3


def unknowns_factor(experiment) -> int:
    """About how many times the unknowns the mesh of :func:`finer_options` has: a confined
    column's layers doubled, SPACE_FACTOR; a 2D mesh's element size halved, its square."""
    return SPACE_FACTOR if experiment.test.kind == "confined-compression" else SPACE_FACTOR ** 2


def finer_options(experiment, options):
    """The mesh options one refinement finer than ``options`` for ``experiment``'s test: a
    confined column twice the layers, otherwise half the element size (indentation: under the
    indenter), each from the default the problem builder would take (ngcart.fem.setups)."""
    from ngcart.fem.setups import MeshOptions
    h = experiment.specimen.thickness
    kind = experiment.test.kind
    o = options or MeshOptions()
    if kind == "confined-compression":
        layers = o.layers or (max(2, math.ceil(h / o.maxh)) if o.maxh else 12)
        return dataclasses.replace(o, layers=SPACE_FACTOR * layers)
    if kind == "unconfined-compression":
        maxh = o.maxh or min(h, experiment.specimen.width / 2) / 4
    else:                                       # indentation: hf, default h/30
        maxh = o.maxh or h / 30
    return dataclasses.replace(o, maxh=maxh / SPACE_FACTOR)


@dataclass
class MeshCheck:
    """The refinement's rival statistic (module doc) of one fit, or why it was not computed."""

    coarse: dict = field(default_factory=dict)       # mesh options and rtol of the fit
    fine: dict = field(default_factory=dict)         # ... of the refinement
    rms: float = 0.0              # rms of e_h over the samples (observable units)
    max: float = 0.0
    space_rms: float | None = None    # rms of its parts e_space and e_time (module doc; None:
    time_rms: float | None = None     # solved once at both)
    space_note: str = "on the fit's time steps"     # how e_space was solved
    potential: float = 0.0        # LM_h = ||r_h||^2 / c
    score: float = 0.0            # LM_refine (module doc)
    raw: float = 0.0              # ||r_h||^2 before the correlation's inflation
    inflation: float = 1.0
    serial_correlation: list = field(default_factory=list)
    chi2_drop: float = 0.0        # 2 r_h^T r_perp - ||r_h||^2: what refining removes from these data
    step: float = 0.0             # lambda of LM_refine
    best: str | None = None       # the best significant move and its statistic
    best_statistic: float = 0.0
    best_given_mesh: float | None = None    # its statistic with r_h projected out too
    competitive: float = COMPETITIVE
    rule: str = "score"
    error: str | None = None
    skipped: str | None = None

    @property
    def statistic(self) -> float:
        """The rule's statistic: LM_refine (rule "score") or LM_h (rule "potential")."""
        return self.score if self.rule == "score" else self.potential

    @property
    def computed(self) -> bool:
        return self.error is None and self.skipped is None

    @property
    def rival(self) -> bool:
        """True when the mesh's error could explain the best move (the rule's statistic >=
        COMPETITIVE LM_best)."""
        return self.computed and self.best is not None and self.statistic >= self.competitive * self.best_statistic

    @property
    def ratio(self) -> float | None:
        return self.statistic / self.best_statistic if self.computed and self.best_statistic > 0 else None

    def explanation(self, unit: str, sigma: float) -> str:
        name = "LM_refine" if self.rule == "score" else "LM_h"
        carried = f", and the residual carries {name} = {self.score:.1f} of it" if self.rule == "score" else ""
        return (f"the mesh's own error rivals the best move: refining the resolution "
                f"({_describe(self.coarse)} -> {_describe(self.fine)}) changes the prediction by "
                f"{self.rms:.3g} {unit} rms ({self.rms / sigma:.2f} sigma); the part the fitted "
                f"parameters cannot absorb is worth LM_h = {self.potential:.1f} in chi^2{carried}, "
                f"against LM = {self.best_statistic:.1f} of {self.best} ({name}/LM = {self.ratio:.2f} "
                f">= {self.competitive:g}): no effect is named; re-run with a finer --accuracy / "
                "--maxh (--layers) before reading effects")

    def to_dict(self) -> dict:
        return {"coarse": self.coarse, "fine": self.fine, "mesh_error_rms": self.rms,
                "mesh_error_max": self.max, "mesh_error_space_rms": self.space_rms,
                "mesh_error_time_rms": self.time_rms, "space_part": self.space_note,
                "LM_h": self.potential, "LM_refine": self.score,
                "refine_step": self.step, "LM_h_white": self.raw, "variance_inflation": self.inflation, "serial_correlation": list(self.serial_correlation),
                "chi2_drop_on_these_data": self.chi2_drop, "best_move": self.best,
                "best_LM": self.best_statistic, "ratio": self.ratio,
                "best_LM_given_mesh_error": self.best_given_mesh, "competitive": self.competitive,
                "rival": self.rival, "error": self.error, "skipped": self.skipped, "rule": self.rule,
                "rule_text": f"no effect is named when {'LM_refine' if self.rule == 'score' else 'LM_h'}"
                             " >= competitive * best_LM (ngcart.loop.meshcheck)"}


def _describe(res: dict) -> str:
    o = res.get("options", {})
    parts = [f"{k} {o[k]:g}" for k in ("maxh", "layers") if o.get(k)]
    parts.append(f"order {o.get('order')}")
    return ", ".join(parts) + f", rtol {res.get('rtol', 0):g}"


def _resolution(bank) -> dict:
    o = bank.options
    return {"options": {"maxh": o.maxh, "layers": o.layers, "order": o.order}, "rtol": bank.rtol}


class Refinement:
    """The finer forward models of the loop's banks, built once per bank and shared by every
    diagnosis of one run of the loop (:func:`check` builds a new one when given none)."""

    def __init__(self, *, competitive: float = COMPETITIVE, rule: str = "score", split: bool | None = None):
        """``split``: solve e_space and e_time apart (True), once at both (False), or by
        SPLIT_UNKNOWNS (None)."""
        if rule not in RULES:
            raise ValueError(f"mesh-check rule {rule!r} is not one of {RULES}")
        self.competitive, self.rule, self.split = competitive, rule, split
        self._banks: dict = {}

    def bank(self, coarse, *, space: bool = True, time: bool = True):
        """A ForwardBank over ``coarse``'s experiment one refinement finer in the mesh
        (``space``) and/or in the time tolerance (``time``), with its executor and journal (the
        journal keys its solves by their options); built once per bank and kind."""
        key = (id(coarse), space, time)
        if key not in self._banks:
            from ngcart.loop.sensitivity import ForwardBank
            options = finer_options(coarse.experiment, coarse.options) if space else coarse.options
            rtol = coarse.rtol / TIME_FACTOR if time else coarse.rtol
            self._banks[key] = (coarse, ForwardBank(coarse.experiment, options, rtol=rtol,
                                                    newton_tol=coarse.newton_tol, jit=coarse.jit,
                                                    executor=coarse.executor, journal=coarse.journal))
        return self._banks[key][1]

    def check(self, fit, best, *, log=None) -> MeshCheck:
        """The mesh check of ``fit`` against its best significant move ``best`` (a Candidate)."""
        out = MeshCheck(best=best.name, best_statistic=best.statistic, competitive=self.competitive,
                        rule=self.rule)
        if fit.bank is None:
            out.skipped = "the fit has no forward bank"
            return out
        split = self.split if self.split is not None else unknowns_factor(fit.experiment) >= SPLIT_UNKNOWNS
        out.coarse = _resolution(fit.bank)
        out.fine = {"options": _resolution(self.bank(fit.bank, time=False))["options"],
                    "rtol": fit.bank.rtol / TIME_FACTOR}
        try:
            if split:
                e_space, out.space_note = _space_part(self.bank(fit.bank, time=False), fit)
                fm = self.bank(fit.bank, space=False).get(fit.kinematics, fit.effects, fit.options)
                e_time = _part(fm, fit, fm.predict(dict(fit.values), adapt=True))
                e_h = e_space + e_time
                out.space_rms, out.time_rms = _rms(e_space), _rms(e_time)
            else:
                fm = self.bank(fit.bank).get(fit.kinematics, fit.effects, fit.options)
                e_h = _part(fm, fit, fm.predict(dict(fit.values), adapt=True))
                out.space_note = "one solve at both"
        except SolverError as e:
            out.error = f"the finer solve failed: {e}"
            if log:
                log(f"mesh check: {out.error}")
            return out
        out.rms, out.max = _rms(e_h), float(np.max(np.abs(e_h)))
        _statistics(out, fit, e_h, best)
        if log:
            parts = (f" (space {out.space_rms:.3g} {out.space_note}, time {out.time_rms:.3g})"
                     if split else "")
            log(f"mesh check ({_describe(out.coarse)} -> {_describe(out.fine)}): mesh error "
                f"{out.rms:.3g} {fit.unit} rms{parts}, LM_h = {out.potential:.1f}, LM_refine = "
                f"{out.score:.1f} against LM = "
                f"{out.best_statistic:.1f} of {out.best}" + (" (rival)" if out.rival else ""))
        return out


def _rms(e) -> float:
    return float(np.sqrt(np.mean(e ** 2)))


def _part(fm, fit, pred) -> np.ndarray:
    """The finer prediction ``pred`` of ``fm`` minus the fit's, at the fit's sample times."""
    return np.concatenate([_at(fm, i, p, t) - c for i, (p, t, c)
                           in enumerate(zip(pred, fit.times, fit.prediction))])


def _space_part(bank, fit) -> tuple:
    """(e_space, how it was solved): the finer mesh replaying the fit's time grids (a step
    whose contact active set cycles on the other mesh is cut: ForwardModel.replay); where the
    replay still fails, the finer mesh adapts its own steps at the fit's rtol (then e_space also
    holds the difference of two grids' time errors of that tolerance)."""
    fm = bank.get(fit.kinematics, fit.effects, fit.options)
    if all(g is not None for g in fit.grids):
        fm.grids = [np.array(g, float) for g in fit.grids]
        try:
            e_space = _part(fm, fit, fm.replay(dict(fit.values)))
        except SolverError as err:
            note = f"adaptive: the replay of the fit's time steps failed ({err})"
        else:
            cut = sum(t.stats.get("cutbacks", 0) for t in fm.trajectories)
            steps = sum(len(g) - 1 for g in fit.grids)
            return e_space, "on the fit's time steps" + (
                f" ({cut} of {steps} cut where the contact active set cycled on the finer mesh)"
                if cut else "")
    else:
        note = "adaptive: the fit has no time grids"
    return _part(fm, fit, fm.predict(dict(fit.values), adapt=True)), note


def _at(fm, i, pred, times) -> np.ndarray:
    """The fine prediction of run ``i`` at the fit's sample times (a run without data samples
    the solver's own steps, which differ between resolutions)."""
    if len(pred) == len(times):
        return np.asarray(pred, float)
    return np.interp(times, fm.sample_times(i), pred)


def _statistics(out: MeshCheck, fit, e_h, best) -> None:
    """LM_h and the other figures of ``out`` (module doc) from the mesh error ``e_h``."""
    sizes = [len(t) for t in fit.times]
    inner = [j for j, name in enumerate(fit.free) if not fit.at_bound.get(name)]
    J = fit.jacobian[:, inner]
    r_h = project_out(J, (e_h / fit.noise)[:, None])[:, 0]
    rp = project_out(J, fit.weighted_residual[:, None])[:, 0]
    out.raw = float(r_h @ r_h)
    g = float(r_h @ rp)
    lam = min(max(g / out.raw, 0.0), LAMBDA_MAX) if out.raw > 0 else 0.0   # the pseudo-move's step
    out.step = lam
    out.serial_correlation = lag1_runs(np.split(rp - lam * r_h, np.cumsum(sizes)[:-1]))
    out.inflation = inflation(r_h, out.serial_correlation, sizes)
    out.potential = out.raw / out.inflation
    out.score = max(2 * lam * g - lam * lam * out.raw, 0.0) / out.inflation if lam > 0 else 0.0
    out.chi2_drop = float(2 * g - out.raw)
    x = np.concatenate(best.signature) / fit.noise          # the move's projected signature
    if out.raw > 0 and float(x @ x) > 0:
        u = r_h / math.sqrt(out.raw)
        xs, rs = x - u * (u @ x), rp - u * (u @ rp)
        out.best_given_mesh = (float(xs @ rs) ** 2 / float(xs @ xs) / best.inflation
                               if float(xs @ xs) > 0 else 0.0)


def check(fit, best, *, refinement: Refinement | None = None, log=None) -> MeshCheck:
    """:meth:`Refinement.check` with a new Refinement unless one is given."""
    return (refinement or Refinement()).check(fit, best, log=log)
