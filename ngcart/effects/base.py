"""The effect contract: a small object that adds its parameters and its term to the biphasic model.

An effect subclasses :class:`Effect`, gives a unique ``name``, a docstring with its equation and
source, and a tuple of :class:`~ngcart.parameters.Param` whose ``null`` value switches it off.
It overrides any of the hooks below; each receives symbolic NGSolve coefficient functions, so a
form is built once and a fit only changes the values of ``ctx.P[...]`` (NGSolve ``Parameter``\\ s).
Register it with :func:`register` (also usable as a class decorator) to make it available by name.

Non-numerical settings (e.g. the fibre directions of ``fibrils``) are *options*: declared in the
class attribute ``options`` (option name -> description), passed to the constructor as keyword
arguments, and given in a model file as a table named after the effect, ``[model.fibrils]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..errors import InputError
from ..parameters import BASE_PARAMS, Param


@dataclass(frozen=True)
class ModelContext:
    """What a hook may use besides the kinematics.

    P: name -> ngsolve.Parameter (current values of all model parameters);
    depth: normalised depth from the articular surface, 0 at the top, 1 at the bottom (reference);
    axisymmetric / finite: the analysis kind.
    """

    P: dict
    depth: object
    axisymmetric: bool
    finite: bool


class Effect:
    """Base class: every hook is the identity (the effect does nothing)."""

    name: ClassVar[str] = ""
    params: ClassVar[tuple[Param, ...]] = ()
    #: False when the term makes a small-strain model nonlinear (Newton must refresh its Jacobian)
    linear: ClassVar[bool] = True
    #: option name -> one-line description (non-numerical settings, constructor keywords)
    options: ClassVar[dict] = {}

    def modulus(self, E, ctx: ModelContext):
        """Young's modulus field (MPa) given the base modulus E."""
        return E

    def permeability(self, k, kin, ctx: ModelContext):
        """Permeability (mm^4/(N s)) given the base permeability k."""
        return k

    def energy(self, kin, ctx: ModelContext):
        """Extra strain-energy density (MPa) of the solid, or None."""
        return None

    def step_energy(self, fc):
        """Extra pseudo-energy density (MPa) that may use the step context ``fc`` (history fields,
        ``fc.dt``, ``fc.kin_prev``), or None.  Its variation is added to the residual, like
        :meth:`energy`'s; prefer it to :meth:`residual` for stresses that derive from a potential
        within a step (its tangent is the exact second derivative, and much cheaper to assemble)."""
        return None

    def residual(self, fc):
        """Extra residual integrand (per unit reference volume, with test functions ``fc.v`` /
        ``fc.q``), or None: for terms that are not an energy, e.g. viscoelastic stresses with
        internal variables (``fc.history_field``, ``fc.on_accept``, ``fc.dt``)."""
        return None

    @classmethod
    def summary(cls) -> str:
        """First line of the docstring."""
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0].strip() if doc else ""

    def __repr__(self):
        return f"{type(self).__name__}()"


REGISTRY: dict[str, type[Effect]] = {}


def register(cls: type[Effect]) -> type[Effect]:
    """Make an effect class available by its ``name`` (model files, ``ngcart effects``).

    Registering a second, different class under a taken name is an error; re-registering the same
    class (same module and qualified name, e.g. a plugin file loaded again) replaces it.
    """
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a non-empty class attribute 'name'")
    old = REGISTRY.get(cls.name)
    if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
        raise InputError(f"effect name '{cls.name}' of {cls.__module__}.{cls.__qualname__} is "
                         f"already used by {old.__module__}.{old.__qualname__}",
                         fix="give the new effect a different name")
    for prm in cls.params:
        if not isinstance(prm, Param):
            raise TypeError(f"{cls.__name__}.params must hold ngcart.parameters.Param objects")
        if prm.name in BASE_PARAMS:
            raise InputError(f"parameter name '{prm.name}' of effect '{cls.name}' is a base "
                             "parameter", fix="give every effect parameter a unique name")
    REGISTRY[cls.name] = cls
    return cls


def make_effect(name: str, *, file: str | None = None, options: dict | None = None) -> Effect:
    """An instance of the registered effect ``name`` (with its ``options`` as keywords)."""
    try:
        cls = REGISTRY[name]
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, REGISTRY, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise InputError(f"unknown effect '{name}'", file=file, where="[model] effects",
                         fix=hint + "known effects: " + (", ".join(sorted(REGISTRY)) or "none yet")
                         + " (list them with 'ngcart effects'; your own effects need "
                           "[model] plugins = [\"my_effect.py\"])") from None
    options = dict(options or {})
    unknown = [k for k in options if k not in cls.options]
    if unknown:
        raise InputError(f"effect '{name}' has no option '{unknown[0]}'", file=file,
                         where=f"[model.{name}]",
                         fix=("its options are " + ", ".join(cls.options)) if cls.options
                         else f"'{name}' takes no options: remove [model.{name}]")
    try:
        return cls(**options)
    except InputError as e:
        raise InputError(e.problem, file=file, where=e.where or f"[model.{name}]", fix=e.fix) from None


def catalog(effects=()) -> dict[str, Param]:
    """Every parameter of the base model plus the named (or given) effects; names must be unique.

    The catalog callable of :func:`ngcart.modelfile.load_model`; raises InputError for an unknown
    effect or a parameter name used twice.
    """
    out = dict(BASE_PARAMS)
    for e in effects:
        cls = type(e) if isinstance(e, Effect) else REGISTRY.get(e) or type(make_effect(e))
        for prm in cls.params:
            if prm.name in out:
                raise InputError(f"parameter name '{prm.name}' of effect '{cls.name}' is already used",
                                 fix="give every effect parameter a unique name")
            out[prm.name] = prm
    return out
