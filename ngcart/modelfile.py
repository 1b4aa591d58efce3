"""Model files: kinematics, effects, parameter values (with units) and the fit's free parameters.

A *catalog* is a callable ``catalog(effects) -> dict[str, Param]`` giving every Param of the base
model plus the named effects (raising InputError for an unknown effect).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .errors import InputError
from .parameters import BASE_PARAMS, Param
from .tomlio import check_keys, choice, dumps, expect_table, read_toml, unknown_name_fix
from .units import format_quantity, to_internal

KINEMATICS = ("small", "finite")
Catalog = Callable[[tuple], "dict[str, Param]"]


@dataclass(frozen=True)
class ModelSpec:
    """kinematics: "small" | "finite"; parameters: every catalog parameter in internal units;
    free: names to fit ([fit] free) or None when the file has no [fit] table."""

    kinematics: str
    effects: tuple[str, ...]
    parameters: dict[str, float]
    free: tuple[str, ...] | None = None
    source: Path | None = None


def base_catalog(effects) -> dict[str, Param]:
    """The base biphasic model's parameters; no effects exist yet (the effects library replaces this)."""
    if effects:
        raise InputError(f"unknown effect {effects[0]!r}", where="[model] effects",
                         fix="no effects are available yet: use effects = []")
    return dict(BASE_PARAMS)


def _names(value, what, *, file, where) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise InputError(f"{what} must be a list of names, got {value!r}", file=file, where=where,
                         fix=f'write {what} = ["E", "k0"]' if what == "free" else f"write {what} = []")
    dup = next((v for v in value if value.count(v) > 1), None)
    if dup is not None:
        raise InputError(f"{dup!r} is listed twice", file=file, where=where, fix="list each name once")
    return tuple(value)


def _catalog(catalog, effects, *, file) -> dict[str, Param]:
    try:
        return catalog(effects)
    except InputError as e:
        raise InputError(e.problem, file=file, where=e.where or "[model] effects", fix=e.fix) from None


def load_model(path, catalog: Catalog = base_catalog) -> ModelSpec:
    """Read a model TOML file; missing [model] keys default to small kinematics and no effects,
    missing parameters take Param.default; each value is unit-converted and range-checked."""
    path = Path(path)
    file = str(path)
    doc = read_toml(path)
    check_keys(doc, ("model", "parameters", "fit"), file=file, where="top level")
    model = expect_table(doc.get("model", {}), file=file, where="[model]")
    check_keys(model, ("kinematics", "effects"), file=file, where="[model]")
    kinematics = choice(model.get("kinematics", "small"), KINEMATICS, file=file, where="[model] kinematics")
    effects = _names(model.get("effects", []), "effects", file=file, where="[model] effects")
    params = _catalog(catalog, effects, file=file)
    given = expect_table(doc.get("parameters", {}), file=file, where="[parameters]")
    for name in given:
        if name not in params:
            raise InputError(f"unknown parameter {name!r}", file=file, where="[parameters]",
                             fix=unknown_name_fix(name, params))
    values = {}
    for name, p in params.items():
        if name in given:
            where = f"[parameters] {name}"
            values[name] = p.check(to_internal(given[name], p.dimension, file=file, where=where), file=file)
        else:
            values[name] = p.check(p.default)
    free = None
    if "fit" in doc:
        fit = expect_table(doc["fit"], file=file, where="[fit]")
        check_keys(fit, ("free",), file=file, where="[fit]", required=("free",))
        free = _names(fit["free"], "free", file=file, where="[fit] free")
        if not free:
            raise InputError("free is empty", file=file, where="[fit] free",
                             fix=f"list parameters to fit (any of {', '.join(params)}) or remove [fit]")
        for name in free:
            if name not in params:
                raise InputError(f"unknown parameter {name!r}", file=file, where="[fit] free",
                                 fix=unknown_name_fix(name, params))
    return ModelSpec(kinematics, effects, values, free, path)


def model_doc(spec: ModelSpec, catalog: Catalog = base_catalog) -> dict:
    """The TOML document of ``spec``: parameters as strings with internal units, e.g. "0.44 MPa"."""
    params = _catalog(catalog, spec.effects, file=None)
    doc = {"model": {"kinematics": spec.kinematics, "effects": list(spec.effects)},
           "parameters": {n: format_quantity(v, params[n].dimension) for n, v in spec.parameters.items()}}
    if spec.free is not None:
        doc["fit"] = {"free": list(spec.free)}
    return doc


def write_model(spec: ModelSpec, path, catalog: Catalog = base_catalog) -> Path:
    """Write ``spec`` as a model TOML file (atomically); ``load_model`` reads it back unchanged."""
    from .results import write_atomic
    return write_atomic(path, dumps(model_doc(spec, catalog)))
