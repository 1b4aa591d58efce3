"""The moves of the measurement loop: what may change in a fitted model, each a test on one footing.

A move changes the model structure and frees parameters; each is scored by the same score
(Lagrange-multiplier) test at the values that reproduce the fitted model (:func:`score`):

  add          an effect the model lacks (if ``Effect.addable_to`` the fit's experiment), in one
               of its forms (``Effect.addable_forms``): its
               "switch" parameters from their nulls; its other non-fixed parameters (e.g. a
               relaxation time) are nuisances, held at their defaults in the test and freed after.
  raise-order  the next term of a series already in the model (role "order", e.g. depth_c2, or
               g2 with its tau2): from its current value (0), after every lower order is free.
  release      a fixed shape constant of an effect in the model (role "shape", e.g. depth_b)
               from its current value, two-sided.
  switch-form  another form of an effect in the model.  *Nested* when the new form reproduces
               the current law exactly at the null of its extra parameters (role "form", e.g. the
               fibre toe strain 0): those are tested from their nulls.  Otherwise *matched*
               (``Effect.match_form``: the new form at the parameters that best reproduce the
               current law) and tested as the blend f + lambda (f_new - f), lambda = 0 (the
               artificial-nesting test of non-nested models: Atkinson 1970, JRSS B 32:323;
               Davidson & MacKinnon 1981, Econometrica 49:781), one degree of freedom, two-sided.

Sensitivities of the prediction to the tested parameters come from the fit's own states: the
moved structure at the null reproduces them, so its sensitivity recursion runs along the
recorded states (with their contact sets) and the fitted model's tangents factorised there,
with no Newton iteration (:meth:`ngcart.loop.forward.ForwardModel.null_columns`; the parameter
term by one residual difference; one factorisation per step for every move of a diagnosis),
where the fitted model carries no internal variables; else from finite differences on the
fit's frozen time grids with a forward model of the moved structure (built once per structure
in the fit's ForwardBank).  A parameter whose prediction leaves its null only quadratically
(``Param.null_order`` 2, e.g. the Donnan pressure ~ c_F0^2) is tested in q = (value - null)^2,
one-sided, with the second-order difference (f(null + h) - f(null))/h^2; its linearised
estimate is null + sqrt(q).

A nuisance that the data cannot determine while the tested parameters sit at their nulls (a
relaxation time while its branch is off: Davies' problem) is not held at one guess: the test is
repeated at each of its ``Param.scan`` values and the largest statistic is taken (the sup-score
test, Davies 1987, Biometrika 74:33), with its p-value multiplied by the number of values
(Bonferroni, conservative); the refit starts from the best value, the next best as alternatives.

Serially correlated noise (:mod:`ngcart.loop.serial`): the lag-1 correlation rho of each run is
estimated from the residual the move would leave (the projected residual minus the move's
signature), taken as 0 unless significant, and the statistic is divided by the variance
inflation (x^T Omega x)/(x^T x) of the signature x under AR(1) runs; white data are unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ngcart.io.errors import SolverError
from ngcart.loop.sensitivity import Space, fd_jacobian, fd_points
from ngcart.loop.serial import inflation, lag1_runs
from ngcart.loop.stats import log10_p, project_out, score_p_value, score_test
from ngcart.physics.effects import REGISTRY, make_effect
from ngcart.physics.model import catalog

KINDS = ("add", "raise-order", "release", "switch-form")
#: the tested "parameter" of a matched form switch
BLEND = "blend"


@dataclass(frozen=True, eq=False)
class Move:
    """One move (see the module doc).  ``effects``/``options``: the structure after the move;
    ``tested``: the parameters of the score test, at ``null`` (the values that reproduce the
    fitted model; ``BLEND`` for a matched switch); ``nuisance``: parameters freed with the move
    but not tested; ``start``: every parameter value of the new structure for the test."""

    kind: str
    effect: str
    effects: tuple
    options: dict
    tested: tuple
    null: dict
    sides: tuple
    nuisance: tuple
    start: dict
    form: str | None = None
    label: str = ""

    @property
    def blend(self) -> bool:
        return self.tested == (BLEND,)

    @property
    def name(self) -> str:
        """What the move does, in a few words (the report's and the JSON's name for it)."""
        if self.kind == "add":
            return f"add {self.effect}" + (f" ({self.form})" if self.form and self._non_default_form() else "")
        if self.kind == "switch-form":
            return f"{self.effect}: switch to the {self.form} form"
        return f"{self.effect}: {self.label or self.kind} ({', '.join(self.tested)})"

    def _non_default_form(self) -> bool:
        return self.form != REGISTRY[self.effect].default_form()

    def to_dict(self) -> dict:
        return {"kind": self.kind, "effect": self.effect, "name": self.name, "form": self.form,
                "tested": list(self.tested), "nuisance": list(self.nuisance),
                "effects_after": list(self.effects), "options_after": self.options}


def _sides(params, null: dict) -> tuple:
    """+1 where the null sits on the lower bound (only larger values are feasible), -1 upper, 0;
    +1 for a parameter tested in (value - null)^2 (``null_order`` 2)."""
    return tuple(1 if params[n].null_order == 2 or null[n] <= params[n].bounds[0]
                 else -1 if null[n] >= params[n].bounds[1] else 0 for n in null)


def _options_with_form(options: dict, effect: str, form: str | None) -> dict:
    out = {k: dict(v) for k, v in options.items()}
    opts = {k: v for k, v in out.get(effect, {}).items() if k != "form"}
    if form is not None and form != REGISTRY[effect].default_form():
        opts["form"] = form
    if opts:
        out[effect] = opts
    else:
        out.pop(effect, None)
    return out


def _add_moves(fit, effect: str) -> list[Move]:
    cls = REGISTRY[effect]
    if not cls.addable_to(getattr(fit, "experiment", None)):
        return []
    forms = cls.addable_forms if cls.addable_forms is not None else (tuple(cls.forms) or (None,))
    out = []
    for form in forms:
        options = _options_with_form(fit.options, effect, form)
        effects = tuple(fit.effects) + (effect,)
        params = catalog(effects, options)
        new = [n for n in params if n not in fit.values]
        switch = tuple(n for n in new if params[n].role == "switch")
        if not switch:
            continue
        null = {n: params[n].null for n in switch}
        nuisance = tuple(n for n in new if params[n].null is None and not params[n].fixed)
        start = dict(fit.values)
        start.update({n: params[n].default for n in new})
        start.update(null)
        out.append(Move("add", effect, effects, options, switch, null, _sides(params, null), nuisance,
                        start, form=form))
    return out


def _in_model_moves(fit, effect: str) -> list[Move]:
    params = catalog(fit.effects, fit.options)
    inst = make_effect(effect, options=fit.options.get(effect))
    own = inst.parameters()
    free = set(fit.free)
    out = []
    # raise-order: the lowest order term that is not free yet, when every lower one is
    orders = sorted((p for p in own if p.role == "order"), key=lambda p: p.order)

    def lower_orders_free(k):
        return all(q.name in free for q in own if q.role in ("switch", "order") and 0 < q.order < k)

    for p in orders:
        if p.name in free:
            continue
        if lower_orders_free(p.order):
            null = {p.name: fit.values[p.name]}
            nuisance = tuple(q.name for q in own if q.order == p.order and q.null is None
                             and q.name not in free)
            out.append(Move("raise-order", effect, tuple(fit.effects), dict(fit.options), (p.name,),
                            null, _sides(params, null), nuisance, dict(fit.values), label=p.label))
        break
    # release: fixed shape constants, from their current values
    for p in own:
        if p.role == "shape" and p.name not in free:
            null = {p.name: fit.values[p.name]}
            out.append(Move("release", effect, tuple(fit.effects), dict(fit.options), (p.name,), null,
                            _sides(params, null), (), dict(fit.values), label=p.label))
    # switch-form: the other forms the effect can map its law onto
    for form in type(inst).forms:
        if form == (inst.form or inst.default_form()):
            continue
        try:
            matched, exact = inst.match_form(fit.values, form)
        except NotImplementedError:
            continue
        options = _options_with_form(fit.options, effect, form)
        new_params = catalog(fit.effects, options)
        start = {n: fit.values[n] for n in new_params if n in fit.values}
        start.update({n: new_params[n].default for n in new_params if n not in start})
        start.update({k: v for k, v in matched.items() if k in new_params})
        if exact:
            extra = tuple(n for n in new_params if n not in params and new_params[n].null is not None)
            null = {n: start[n] for n in extra}
            out.append(Move("switch-form", effect, tuple(fit.effects), options, extra, null,
                            _sides(new_params, null), (), start, form=form,
                            label=new_params[extra[0]].label if extra else ""))
        else:
            out.append(Move("switch-form", effect, tuple(fit.effects), options, (BLEND,), {BLEND: 0.0},
                            (0,), (), start, form=form))
    return out


def moves_for(fit, candidates=None) -> list[Move]:
    """Every move the fitted model admits: adding each registered effect it lacks (only those in
    ``candidates`` when given), and the moves of the effects it has."""
    names = [e for e in (candidates if candidates is not None else sorted(REGISTRY)) if e not in fit.effects]
    out = []
    for e in names:
        out += _add_moves(fit, e)
    for e in fit.effects:
        if candidates is None or e in candidates or e in REGISTRY:
            out += _in_model_moves(fit, e)
    return out


def free_after(fit, move: Move) -> tuple:
    """Free parameters after ``move``: the fit's (those the new structure still has), the tested
    ones, the nuisances, and for a form switch the new form's non-fixed parameters."""
    params = catalog(move.effects, move.options)
    keep = tuple(n for n in fit.free if n in params)
    if move.blend:
        return keep + tuple(n for n in params if n not in fit.values and not params[n].fixed)
    return keep + tuple(n for n in move.tested + move.nuisance if n not in keep)


# ----------------------------------------------------------------------------- scoring



def _of_move(attr: str) -> property:
    """A read-only view of the candidate's ``move.<attr>``."""
    return property(lambda self: getattr(self.move, attr))


@dataclass(eq=False)
class Candidate:
    """A move scored against the fitted model (see :func:`score`)."""

    move: Move
    statistic: float
    p_value: float
    predicted_chi2: float
    predicted_rms_over_noise: float
    estimate: dict               # linearised value of the tested parameters after the move
    signature: list              # per run: the projected, best feasible signature (observable units)
    signature_free: list         # per run: projected signature with the unconstrained coefficient
    null_mismatch: float | None  # max |prediction at null - fitted prediction| / sigma (check_null)
    adjusted: dict = field(default_factory=dict)   # fitted parameters re-adjusted (linearised)
    rank: int = 0
    error: str | None = None
    scan: dict | None = None     # sup-score test: the nuisance, its values and the statistics
    alternatives: list = field(default_factory=list)   # the next best scan points (Candidates)
    serial_correlation: list = field(default_factory=list)  # per run: lag-1 rho of the noise (0: white)
    inflation: float = 1.0       # variance inflation of the statistic by that correlation (divided out)

    # the move's parts, for the readers of a diagnosis
    effect = _of_move("effect")
    kind = _of_move("kind")
    name = _of_move("name")
    parameters = _of_move("tested")
    null = _of_move("null")
    sides = _of_move("sides")

    @property
    def nuisance(self) -> dict:
        return {n: self.move.start[n] for n in self.move.nuisance}

    @property
    def scored(self) -> bool:
        """False when the move's sensitivity could not be computed (``error`` says why): its
        statistic is then unknown -- not zero -- and no verdict may rest on its absence."""
        return self.error is None

    @property
    def feasible(self) -> bool:
        return self.scored and self.statistic > 0

    @property
    def log10_p(self) -> float:
        """log10 of the p-value, also where the p-value itself underflows to 0 (with the scan's
        Bonferroni factor)."""
        lg = log10_p(self.statistic, self.sides) + (math.log10(self.scan["bonferroni"]) if self.scan else 0.0)
        return min(lg, 0.0)

    @property
    def rank_key(self) -> float:
        """log10 p of the *uncorrected* statistic (the linearised drop of chi^2): the moves are
        ranked by how much of the misfit they would explain, and are significant only by the
        p-value corrected for serial correlation.  (While another effect is missing, its
        signature left in the residual inflates a move's estimated correlation; ranking by the
        corrected statistic would demote a right move behind a wrong one.)"""
        raw = self.statistic * self.inflation
        lg = log10_p(raw, self.sides) + (math.log10(self.scan["bonferroni"]) if self.scan else 0.0)
        return min(lg, 0.0)

    def start_values(self) -> list[dict]:
        """Start points of the refit after the move: the linearised estimate with the fitted
        parameters re-adjusted, the estimate alone, and a tenth of the way from the null (where
        the solver surely runs); a matched form switch starts at the matched values."""
        m = self.move
        base = dict(m.start)
        if m.blend:
            return [base]
        est = {k: v for k, v in self.estimate.items()}
        timid = {k: m.null[k] + 0.1 * (v - m.null[k]) for k, v in est.items()}
        adjusted = {k: v for k, v in self.adjusted.items() if k in base}
        return [dict(base, **adjusted, **est), dict(base, **est), dict(base, **timid)]

    def to_dict(self) -> dict:
        side = {1: "one-sided (>= null)", -1: "one-sided (<= null)", 0: "two-sided"}
        ok = self.scored
        return {"move": self.move.to_dict(), "kind": self.kind, "name": self.name, "effect": self.effect,
                "rank": self.rank, "scored": ok, "statistic": self.statistic if ok else None,
                "p_value": self.p_value if ok else None, "log10_p_value": self.log10_p if ok else None,
                "predicted_rms_over_noise": self.predicted_rms_over_noise,
                "predicted_chi2": self.predicted_chi2, "parameters": list(self.parameters),
                "null": self.null, "test": ", ".join(side[s] for s in self.sides),
                "linearised_estimate": self.estimate, "readjusted_fit_parameters": self.adjusted,
                "nuisance_at_start": self.nuisance, "nuisance_scan": self.scan,
                "null_mismatch_over_noise": self.null_mismatch, "error": self.error,
                "serial_correlation": {"lag1_per_run": list(self.serial_correlation),
                                       "variance_inflation": self.inflation}}


def _scanned(move: Move, params) -> tuple[str | None, tuple]:
    """(the nuisance to scan, its values) of ``move``: the first nuisance with Param.scan values."""
    for n in move.nuisance:
        if params[n].scan:
            return n, tuple(params[n].scan)
    return None, ()


def score(fit, move: Move, *, check_null: bool = False, log=None, records=None) -> Candidate:
    """Score test of ``move`` against the fitted model ``fit`` (see the module doc);
    ``records``: see :func:`_score_at` (default: computed here when a replay applies)."""
    params = catalog(move.effects, move.options)
    records = records if records is not None else fit_records(fit)
    name, values = _scanned(move, params) if not move.blend else (None, ())
    if not values:
        return _score_at(fit, move, check_null=check_null, log=log, records=records)
    import dataclasses
    scored = [_score_at(fit, dataclasses.replace(move, start=dict(move.start, **{name: v})),
                        check_null=check_null and i == 0, log=log, records=records)
              for i, v in enumerate(values)]
    ok = [c for c in scored if c.error is None]
    if not ok:
        return scored[0]
    ok.sort(key=lambda c: -c.statistic)
    best = ok[0]
    best.p_value = min(1.0, best.p_value * len(values))
    best.scan = {"parameter": name, "values": [c.move.start[name] for c in scored],
                 "statistics": [c.statistic for c in scored], "bonferroni": len(values)}
    best.alternatives = [c for c in ok[1:3] if c.statistic > 0]
    return best


#: step of the second-order difference of a parameter with null_order 2, relative to its default
QUADRATIC_STEP = 0.1


def params_of(move: Move) -> dict:
    return catalog(move.effects, move.options)


def _quadratic_column(fm, values, name, prm, base, jac, j):
    """Column j of ``jac`` for a parameter whose prediction leaves the null only quadratically
    (``Param.null_order`` 2): the derivative with respect to q = (value - null)^2,
    (f(null + h) - f(null))/h^2 (error O(h)), h = QUADRATIC_STEP |default| toward the feasible
    side.  The score test is then the one-sided test of q = 0 (its scale does not matter)."""
    h = QUADRATIC_STEP * (abs(prm.default) or 1.0)
    null = values[name]
    if null + h > prm.bounds[1]:
        h = -h
    pert = fm.predict(dict(values, **{name: null + h}), adapt=False, follow=True)
    fm.model.set(**values)
    for i, (p, b) in enumerate(zip(pert, base)):
        jac[i][:, j] = (p - b) / (h * h)


#: the parameter step (in the test's theta = value / scale) of the replayed sensitivities: the
#: residual difference is exact for a residual affine in the parameter, O(step) otherwise
REPLAY_STEP = 1e-6


class FitRecords:
    """The fit's states on its grids (:meth:`ngcart.loop.forward.ForwardModel.record`, solved
    once when first needed) and the moves' sensitivities replayed along them
    (:meth:`~ngcart.loop.forward.ForwardModel.null_columns`): :meth:`batch` computes many moves'
    columns in one replay (one factorisation per step for all), :meth:`columns` returns one."""

    def __init__(self, fit):
        self.fit, self._records, self._columns = fit, None, {}

    def __call__(self) -> list:
        if self._records is None:
            self._records = self.fit.forward().record(self.fit.values)
        return self._records

    @staticmethod
    def _key(request) -> tuple:
        fm, values, names, steps = request
        return id(fm), tuple(sorted(values.items())), tuple(names), tuple(steps)

    def _full(self, request) -> tuple:
        """The request with every value of its model (a worker's model starts at defaults)."""
        fm, values, names, steps = request
        return fm, dict(fm.model.values, **values), names, steps

    def batch(self, requests) -> None:
        """Replay the columns of ``requests`` ((moved forward model, values, names, steps)) not
        yet computed, together."""
        todo = [r for r in requests if self._key(r) not in self._columns]
        if not todo:
            return
        cols = self.fit.forward().null_columns(self.fit.values, [self._full(r) for r in todo], self)
        for r, c in zip(todo, cols):
            self._columns[self._key(r)] = c

    def columns(self, fm, values, names, steps) -> list:
        """Per run d prediction / d value of ``names`` of the moved structure ``fm`` at its null
        ``values`` (value steps ``steps``), shape (n_samples_i, len(names))."""
        request = (fm, values, tuple(names), tuple(steps))
        self.batch([request])
        return self._columns.pop(self._key(request))


def fit_records(fit) -> FitRecords:
    """The :class:`FitRecords` of ``fit``: what the score tests replay."""
    return FitRecords(fit)


def _null_request(fit, move: Move, fm, params, values: dict):
    """The null-replay request (fm, values, names, value steps) of ``move`` at ``values``, or
    None where its sensitivities come from difference quotients (no parameter of null order 1,
    or a structure whose null the fit's records cannot replay)."""
    linear = [n for n in move.tested if params[n].null_order != 2]
    fitted = fit.bank.get(fit.kinematics, fit.effects, fit.options)
    if not linear or not fm.replay_supported(fitted):
        return None
    dv = Space(move.tested, params, values, linear=True).dvalue_dtheta(values)
    return fm, dict(values), tuple(linear), tuple(REPLAY_STEP * dv[move.tested.index(n)] for n in linear)


def _starts(move: Move, params) -> list[dict]:
    """The values a move is scored at: its start, or one per scan value of its nuisance."""
    name, scan = _scanned(move, params) if not move.blend else (None, ())
    return [dict(move.start, **{name: v}) for v in scan] or [dict(move.start)]


def replayed_nulls(fit, moves) -> list[tuple]:
    """The null-replay requests of the score tests of ``moves`` (:func:`_null_request`): what a
    diagnosis replays in one batch (:meth:`FitRecords.batch`)."""
    out = []
    for move in moves:
        if not move.tested or move.blend:
            continue
        params = catalog(move.effects, move.options)
        fm = fit.forward(move.effects, move.options)
        for start in _starts(move, params):
            req = _null_request(fit, move, fm, params, start)
            if req is not None:
                out.append(req)
    return out


def replayed_solves(fit, moves) -> list[tuple]:
    """(forward model, values) of every perturbed run the score tests of ``moves`` solve on the
    fit's grids (finite differences, second-order columns, blends; not the columns replayed from
    the fit's states): what a diagnosis solves ahead in one batch
    (:func:`ngcart.loop.forward.solve_ahead`).  Mirrors :func:`_score_at` without check_null."""
    out = []
    for move in moves:
        if not move.tested:
            continue
        params = catalog(move.effects, move.options)
        fm = fit.forward(move.effects, move.options)
        for start in _starts(move, params):
            if move.blend:
                out.append((fm, start))
                continue
            values = dict(fm.model.values, **start)
            if _null_request(fit, move, fm, params, start) is None:
                out += [(fm, v) for v in fd_points(values, Space(move.tested, params, values, linear=True))]
            for n in move.tested:
                if params[n].null_order == 2:
                    h = QUADRATIC_STEP * (abs(params[n].default) or 1.0)
                    h = -h if start[n] + h > params[n].bounds[1] else h
                    out.append((fm, dict(start, **{n: start[n] + h})))
    return out


def halved(grid) -> np.ndarray:
    """The time grid with a step's midpoint inserted into every step."""
    g = np.asarray(grid, float)
    out = np.empty(2 * len(g) - 1)
    out[0::2], out[1::2] = g, 0.5 * (g[1:] + g[:-1])
    return out


def _quadratic_columns(fm, values, params, move, base, jac) -> None:
    """The second-order column (:func:`_quadratic_column`) of every tested parameter with
    ``null_order`` 2, written into ``jac``."""
    for j, name in enumerate(move.tested):
        if params[name].null_order == 2:
            _quadratic_column(fm, values, name, params[name], base, jac, j)


def _difference_quotients(fm, values, space, params, move, base, log) -> list:
    """Per-run d prediction / d theta of ``move.tested`` by differences on ``fm``'s grids from
    ``base``: forward differences, and the second-order columns where ``null_order`` is 2."""
    _, jac = fd_jacobian(fm, values, space, base=base, log=log)
    _quadratic_columns(fm, values, params, move, base, jac)
    return jac


def _score_at(fit, move: Move, *, check_null: bool = False, log=None, records=None) -> Candidate:
    """The score test of ``move`` with its nuisances at ``move.start``; ``records`` (from
    :func:`fit_records`): the sensitivities replay the fit's states instead of re-solving
    (:meth:`FitRecords.columns`), where the structure allows it."""
    runs = [len(t) for t in fit.times]
    n = sum(runs)
    empty = [np.zeros(k) for k in runs]

    def failed(msg):
        return Candidate(move, 0.0, 1.0, fit.chi2, fit.rms_over_noise, dict(move.null), empty, empty,
                         None, error=msg)

    if not move.tested:
        return failed("the move tests no parameter")
    fm = fit.forward(move.effects, move.options)
    values = dict(move.start)
    try:
        if move.blend:
            # d/d lambda of f + lambda (f_new - f): the matched new form's prediction minus the fit's
            new = fm.predict(values, adapt=False, follow=True)
            jac = [(a - b)[:, None] for a, b in zip(new, fit.prediction)]
            base, dv = fit.prediction, np.ones(1)
        else:
            params = catalog(move.effects, move.options)
            space = Space(move.tested, params, values, linear=True)
            # the null reproduces the fitted model, so the fit's prediction (same grids) is the base
            # of the difference quotient; check_null replays the null to verify that (one more run)
            base = fm.predict(values, adapt=False, follow=True) if check_null else fit.prediction
            dv = space.dvalue_dtheta(values)
            req = _null_request(fit, move, fm, params, values) if records is not None else None
            if req is not None:
                # replay the fit's states: d prediction / d theta with theta steps REPLAY_STEP
                linear_names = req[2]
                cols = records.columns(*req)
                jac = [np.zeros((len(b), len(move.tested))) for b in base]
                for k, tested in enumerate(linear_names):
                    j = move.tested.index(tested)
                    for i, c in enumerate(cols):
                        jac[i][:, j] = c[:, k] * dv[j]
                _quadratic_columns(fm, values, params, move, base, jac)
            else:
                try:
                    jac = _difference_quotients(fm, values, space, params, move, base, log)
                except SolverError as e:
                    # a perturbed run the fit's grids do not carry (e.g. an active set that
                    # settles on the fit's steps but not 1e-6 away): again with every step
                    # halved, the base solved on those grids too (like compared with like)
                    if log:
                        log(f"move {move.name}: on the fit's time grids: {e}; again with the steps halved")
                    fm.grids = [None if g is None else halved(g) for g in fit.grids]
                    finer = fm.predict(values, adapt=False, follow=True)
                    jac = _difference_quotients(fm, values, space, params, move, finer, log)
            for j, name in enumerate(move.tested):
                if params[name].null_order == 2:
                    dv[j] = 1.0
    except SolverError as e:
        if log:
            log(f"move {move.name}: not scored: {e}")
        return failed(f"the solver failed ({e})")
    mismatch = (float(np.max(np.abs(np.concatenate(base) - np.concatenate(fit.prediction)))) / fit.noise
                if check_null and not move.blend else None)
    Jpsi = np.vstack(jac) / fit.noise
    inner = [j for j, name in enumerate(fit.free) if not fit.at_bound.get(name)]
    J = fit.jacobian[:, inner]
    r = fit.weighted_residual
    st = score_test(J, Jpsi, r, move.sides)
    Jp = project_out(J, Jpsi)
    # serially correlated noise: the statistic's variance is x^T Omega x, not x^T x, along the
    # move's signature x; rho per run from the residual the move would leave (ngcart.loop.serial)
    rp = project_out(J, r[:, None])[:, 0]
    rhos = lag1_runs(np.split(rp - st.signature, np.cumsum(runs)[:-1]))
    infl = inflation(st.signature, rhos, runs)
    lm = st.statistic / infl
    coef_free = np.linalg.lstsq(Jp, project_out(J, r[:, None])[:, 0], rcond=None)[0]
    split = np.cumsum(runs)[:-1]
    sig = np.split(st.signature * fit.noise, split)
    sig_free = np.split(Jp @ coef_free * fit.noise, split)
    quadratic = {n for n in move.tested if not move.blend and params_of(move)[n].null_order == 2}
    estimate = {name: move.null[name] + (math.sqrt(max(float(d), 0.0)) if name in quadratic
                                         else float(d * dv[j]))
                for j, (name, d) in enumerate(zip(move.tested, st.delta))}
    # the fitted parameters' linearised response to the move: d theta = J+ (r - Jpsi delta)
    dtheta = np.zeros(len(fit.free))
    if inner:
        dtheta[inner] = np.linalg.lstsq(J, r - Jpsi @ st.delta, rcond=None)[0]
    theta = fit.space.theta(fit.values) + dtheta
    lo, hi = fit.space.bounds()
    adjusted = fit.space.values(np.clip(theta, lo, hi))
    chi2_after = max(fit.chi2 - st.statistic, 0.0)
    return Candidate(move, lm, score_p_value(lm, move.sides), chi2_after, math.sqrt(chi2_after / n),
                     estimate, sig, sig_free, mismatch, adjusted=adjusted, serial_correlation=rhos,
                     inflation=infl)
