"""The case fields a solution can be differentiated with respect to (and fitted in), and how each enters.

A *parameter* is a real-valued case field that enters the equations: a constant of the laws
(physics.Laws), the inclination, or the inlet and base data. Each is written once here with

* ``law``: the Laws attribute (or mu_s, mu_m, I0 of its rheology) it sets, None when it enters
  only through the boundary data;
* ``scale``: the law value per unit of the case value (the inclination: radians per degree, so
  that derivatives are per degree, as the case writes theta);
* ``inlet``: the inlet datum it is (model/inlet.INLET_DATA: height, mean, slip, fraction), when it
  enters the inlet data (u0, f0, h0, the base slip) and the flux Q they carry; else None;
* ``scenes``: where it applies. In a ``segregation`` scene the flow is prescribed data computed
  from the case (its height, velocity and stresses are numpy functions of theta, a, mu(I), r,
  the inlet), frozen and not differentiated: only b and c, which enter the species equation
  alone, apply there. ``flow`` is monodisperse: r, b, c and the concentration do not enter it.

What is not a parameter: the names, the choices (profiles, transport, scheme), the numerics,
and chute.length (it moves the mesh and the stations, not a coefficient of the equations).

The fit bounds come from the schema's own constraints (pydantic field metadata: gt, ge, lt,
le), never retyped here.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

from .errors import InputError
from .loading import case_from_dict
from .schema import Case
from .tables import read_table

BOTH = ("flow", "coupled")
QUANTITIES = ("h", "v_avg", "ycom_H", "ycom_L", "dycom")
BINARY_QUANTITIES = ("ycom_H", "ycom_L", "dycom")


@dataclass(frozen=True)
class Parameter:
    key: str
    law: str | None = None
    scale: float = 1.0
    inlet: str | None = None
    scenes: tuple[str, ...] = BOTH


PARAMETERS = {p.key: p for p in (
    Parameter("material.density_ratio", "r", scenes=("coupled",)),
    Parameter("material.solids_fraction", "phi"),
    Parameter("material.mu_s", "mu_s"),
    Parameter("material.mu_m", "mu_m"),
    Parameter("material.I0", "I0"),
    Parameter("material.a", "a"),
    Parameter("material.b", "b", scenes=("coupled", "segregation")),
    Parameter("material.c", "c", scenes=("coupled", "segregation")),
    Parameter("chute.theta_deg", "theta", scale=math.pi / 180.0),
    Parameter("inlet.height", inlet="height"),
    Parameter("inlet.velocity.mean", inlet="mean"),
    Parameter("inlet.concentration.value", inlet="fraction", scenes=("coupled",)),
    Parameter("base.slip_velocity", inlet="slip"),
)}

NOT_PARAMETERS = {
    "chute.length": "it moves the mesh and the stations (x = 0.1 L ... L), not a coefficient of the equations",
    "numerics": "it is a numerical setting, not a parameter of the model",
    "flow": "the prescribed flow of a segregation scene is frozen data, not differentiated",
}


def quantities(scene: str) -> tuple[str, ...]:
    """The output quantities of a scene: the centres of mass only where there is an f field."""
    return QUANTITIES if scene != "flow" else ("h", "v_avg")


def check(case: Case, key: str) -> Parameter:
    """The parameter ``key`` of ``case``, or an InputError naming the key and why it does not apply."""
    p = PARAMETERS.get(key)
    if p is None:
        block = key.split(".")[0]
        why = NOT_PARAMETERS.get(key) or NOT_PARAMETERS.get(block)
        if why:
            raise InputError(f"--wrt/--fit {key}: not a parameter of the equations ({why}). "
                             f"Parameters: {', '.join(PARAMETERS)}.")
        hint = difflib.get_close_matches(key, list(PARAMETERS), n=1)
        raise InputError(f"--wrt/--fit {key}: unknown parameter" + (f" (did you mean {hint[0]}?)" if hint else "")
                         + f". Parameters: {', '.join(PARAMETERS)}.")
    if case.scene not in p.scenes:
        if case.scene == "segregation":
            why = ("in a segregation scene it enters the prescribed flow (height, velocity, stresses), which is "
                   "frozen data computed from the case and not differentiated; only material.b and material.c "
                   "apply. Use scene coupled to differentiate with respect to it")
        else:
            why = "scene flow is monodisperse: it has no f field, and r, b, c and the concentration do not enter it"
        raise InputError(f"--wrt/--fit {key} does not apply to case '{case.name}': {why}.")
    if key == "inlet.velocity.mean" and case.inlet.velocity.profile == "table":
        raise InputError(f"--wrt/--fit {key}: the inlet velocity of case '{case.name}' is a table (no mean enters "
                         "the equations); differentiate with respect to inlet.height or base.slip_velocity instead.")
    if key == "inlet.height":
        _check_tables_end_away_from(case)
    if key == "inlet.concentration.value" and case.inlet.concentration.profile == "table":
        raise InputError(f"--wrt/--fit {key}: the inlet concentration of case '{case.name}' is a table (no value "
                         "enters the equations).")
    return p


def _check_tables_end_away_from(case: Case) -> None:
    """A table profile continues constant beyond its last point: if that point is the inlet surface
    y = h0, the data at the surface node have a kink in h0 (left and right derivatives differ)."""
    h0 = case.inlet.height
    for name, block in (("velocity", case.inlet.velocity), ("concentration", case.inlet.concentration)):
        if block is None or block.profile != "table":
            continue
        y_last = float(read_table(block.file, name, -math.inf, math.inf)[-1, 0])
        if abs(y_last - h0) <= 1e-12 * h0:
            raise InputError(
                f"--wrt/--fit inlet.height: the inlet {name} table of case '{case.name}' ends at y = {y_last:g} = h0, "
                "beyond which the profile continues constant, so the inlet data are not differentiable in h0 there "
                "(the derivatives from below and above differ). Extend the table beyond h0 (one more point "
                "suffices) to differentiate with respect to inlet.height.")


def check_all(case: Case, keys) -> tuple[str, ...]:
    """The keys checked (``check``), without repeats, in the order given."""
    if not keys:
        raise InputError("give at least one parameter (--wrt KEY or --fit KEY), e.g. --wrt material.c. "
                         f"Parameters: {', '.join(PARAMETERS)}.")
    out = []
    for k in keys:
        check(case, k)
        if k not in out:
            out.append(k)
    return tuple(out)


def value(case: Case, key: str) -> float:
    """The value of ``key`` in the case, as the case writes it (theta in degrees)."""
    node = case
    for part in key.split("."):
        node = getattr(node, part)
    return float(node)


def with_values(case: Case, values: dict[str, float]) -> Case:
    """The case with the parameters ``values`` (key -> value), validated again (bounds, scene rules)."""
    data = case.model_dump(mode="json")
    for key, v in values.items():
        node = data
        *path, last = key.split(".")
        for part in path:
            node = node[part]
        node[last] = float(v)
    return case_from_dict(data, f"case '{case.name}' with {', '.join(f'{k} = {v:.10g}' for k, v in values.items())}")


def bounds(key: str) -> tuple[float, float, bool, bool]:
    """(lower, upper, lower_open, upper_open) of ``key`` from the schema's constraints (±inf when none)."""
    from pydantic import BaseModel

    model: type[BaseModel] = Case
    *path, last = key.split(".")
    for part in path:
        ann = model.model_fields[part].annotation
        model = next(a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel))
    lo, hi, lo_open, hi_open = -math.inf, math.inf, False, False
    for m in model.model_fields[last].metadata:
        for name, is_lower, is_open in (("gt", True, True), ("ge", True, False), ("lt", False, True),
                                        ("le", False, False)):
            v = getattr(m, name, None)
            if v is None:
                continue
            if is_lower:
                lo, lo_open = float(v), is_open
            else:
                hi, hi_open = float(v), is_open
    return lo, hi, lo_open, hi_open


def law_names(keys) -> tuple[str, ...]:
    """The Laws attributes the keys set (each once)."""
    return tuple(dict.fromkeys(PARAMETERS[k].law for k in keys if PARAMETERS[k].law is not None))
