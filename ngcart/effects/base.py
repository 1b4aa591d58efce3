"""The effect contract: a small object that adds its parameters and its term to the biphasic model.

An effect subclasses :class:`Effect`, gives a unique ``name``, a docstring with its equation and
source, and a tuple of :class:`~ngcart.parameters.Param` whose ``null`` value switches it off.
It overrides any of the hooks below; each receives symbolic NGSolve coefficient functions, so a
form is built once and a fit only changes the values of ``ctx.P[...]`` (NGSolve ``Parameter``\\ s).
Register it with :func:`register` (also usable as a class decorator) to make it available by name.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..errors import InputError
from ..parameters import Param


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

    def modulus(self, E, ctx: ModelContext):
        """Young's modulus field (MPa) given the base modulus E."""
        return E

    def permeability(self, k, kin, ctx: ModelContext):
        """Permeability (mm^4/(N s)) given the base permeability k."""
        return k

    def energy(self, kin, ctx: ModelContext):
        """Extra strain-energy density (MPa) of the solid, or None."""
        return None

    def residual(self, fc):
        """Extra residual integrand (per unit reference volume, with test functions ``fc.v`` /
        ``fc.q``), or None: for terms that are not an energy, e.g. viscoelastic stresses with
        internal variables (``fc.history_field``, ``fc.on_accept``, ``fc.dt``)."""
        return None

    def __repr__(self):
        return f"{type(self).__name__}()"


REGISTRY: dict[str, type[Effect]] = {}


def register(cls: type[Effect]) -> type[Effect]:
    """Make an effect class available by its ``name`` (model files, ``ngcart effects``)."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a non-empty class attribute 'name'")
    REGISTRY[cls.name] = cls
    return cls


def make_effect(name: str, *, file: str | None = None) -> Effect:
    try:
        return REGISTRY[name]()
    except KeyError:
        import difflib
        close = difflib.get_close_matches(name, REGISTRY, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise InputError(f"unknown effect '{name}'", file=file, where="[model] effects",
                         fix=hint + "known effects: " + (", ".join(sorted(REGISTRY)) or "none yet")
                         + " (list them with 'ngcart effects')") from None
