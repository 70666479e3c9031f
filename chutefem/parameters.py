"""The case fields a solution can be differentiated with respect to (and fitted in), and how each enters.

A *parameter* is a real-valued case field that enters the equations: a constant of the laws
(physics.Laws), the inclination, or the inlet and base data. Each is written once here with

* ``law``: the Laws attribute (or mu_s, mu_m, I0 of its rheology) it sets, None when it enters
  only through the boundary data;
* ``scale``: the law value per unit of the case value (the inclination: radians per degree, so
  that derivatives are per degree, as the case writes theta);
* ``inlet``: the inlet datum it is (model/inlet.INLET_DATA: height, mean, slip, fraction), when it
  enters the inlet data (u0, f0, h0, the base slip) and the flux Q they carry; else None;
* ``species``: which solved species an inlet fraction is (0-based, model order), the reference
  (the lightest, the remainder) absorbing its change;
* ``scenes``: where it applies. In a ``segregation`` scene the flow is prescribed data computed
  from the case (its height, velocity and stresses are numpy functions of theta, a, mu(I), r,
  the inlet), frozen and not differentiated: only b and c, which enter the species equation
  alone, apply there. ``flow`` is monodisperse: r, b, c and the concentration do not enter it.

A mixture's species give parameters of their own: ``material.species.<name>.density`` (it sets
r_i = rho_i / rho_ref of that species, per unit of density as the case writes it; the reference's
sets every ratio) and ``inlet.concentration.values.<name>`` (a solved species' uniform inlet
fraction, the reference absorbing the change; ``species_parameter``).

What is not a parameter: the names, the choices (profiles, transport, scheme), the numerics,
and chute.length (it moves the mesh and the stations, not a coefficient of the equations).

The fit bounds come from the schema's own constraints (pydantic field metadata: gt, ge, lt,
le), never retyped here.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field

from .errors import InputError
from .loading import case_from_dict
from .model.mixture import species_fields
from .schema import Case
from .tables import read_table

BOTH = ("flow", "coupled")
QUANTITIES = ("h", "v_avg", "ycom_H", "ycom_L", "dycom")
BINARY_QUANTITIES = ("ycom_H", "ycom_L", "dycom")
SPECIES_DENSITY = re.compile(r"^material\.species\.([A-Za-z][A-Za-z0-9_]*)\.density$")
SPECIES_FRACTION = re.compile(r"^inlet\.concentration\.values\.([A-Za-z][A-Za-z0-9_]*)$")


@dataclass(frozen=True)
class Parameter:
    """A case field that enters the equations: the law values it sets (``law`` with d law/d value
    ``scale``, and ``more_laws``, (name, scale) pairs, for a reference density that sets every ratio),
    the inlet datum it is, the solved species of an inlet fraction, and the scenes it applies to."""

    key: str
    law: str | None = None
    scale: float = 1.0
    inlet: str | None = None
    scenes: tuple[str, ...] = BOTH
    species: int = 0
    more_laws: tuple = field(default=())

    @property
    def laws(self) -> dict[str, float]:
        """law name -> d(law value)/d(case value)."""
        return ({self.law: self.scale} if self.law is not None else {}) | dict(self.more_laws)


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


def quantities(case: Case) -> tuple[str, ...]:
    """The output quantities of a case: h and v_avg, and with species Delta y_com and every species'
    centre of mass (the binary shortcut's ycom_H, ycom_L; a species list's ycom_<name>)."""
    if case.scene == "flow":
        return ("h", "v_avg")
    if case.material.species is None:
        return QUANTITIES
    return ("h", "v_avg", "dycom", *(f"ycom_{n}" for n in case.mixture().names))


def species_parameter(case: Case, key: str) -> Parameter | None:
    """The parameter of a mixture's species that ``key`` names (None: not such a key); an InputError
    when the case has no such species, or when the key is the reference's inlet fraction."""
    m = SPECIES_DENSITY.match(key) or SPECIES_FRACTION.match(key)
    if m is None:
        return None
    mixture = case.mixture()
    if case.material.species is None or m.group(1) not in mixture.names:
        names = ", ".join(mixture.names) if case.material.species is not None else "none (no material.species)"
        raise InputError(f"--wrt/--fit {key}: case '{case.name}' has no species {m.group(1)!r} (its species: {names}).")
    return parameter_of(mixture, key)


def parameter_of(model_or_mixture, key: str) -> Parameter:
    """The parameter ``key`` of a model (or of its mixture): a static one (PARAMETERS) or a species'."""
    mixture = getattr(model_or_mixture, "mixture", model_or_mixture)
    if key in PARAMETERS:
        return PARAMETERS[key]
    m = SPECIES_DENSITY.match(key)
    if m is not None:
        i, names = mixture.names.index(m.group(1)), ratio_names(len(mixture.solved))
        if i > 0:  # r_i = rho_i / rho_ref
            return Parameter(key, names[i - 1], 1.0 / mixture.unit, scenes=("coupled",))
        laws = tuple((n, -r / mixture.unit) for n, r in zip(names, mixture.solved_ratios))
        return Parameter(key, scenes=("coupled",), more_laws=laws)  # the reference sets every ratio
    m = SPECIES_FRACTION.match(key)
    i = mixture.names.index(m.group(1)) if m is not None else 0
    if i == 0:
        raise InputError(f"--wrt/--fit {key}: the reference species {mixture.names[0]!r} (the lightest) has the "
                         "remainder of the others' inlet fractions, not a fraction of its own: differentiate with "
                         "respect to the others' (inlet.concentration.values.<name>, the reference absorbing the "
                         "change)")
    return Parameter(key, inlet="fraction", scenes=("coupled",), species=i - 1)


def check(case: Case, key: str) -> Parameter:
    """The parameter ``key`` of ``case``, or an InputError naming the key and why it does not apply."""
    p = PARAMETERS.get(key) or species_parameter(case, key)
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
    if p.inlet == "fraction" and case.inlet.concentration.profile == "table":
        raise InputError(f"--wrt/--fit {key}: the inlet concentration of case '{case.name}' is a table (no value "
                         "enters the equations).")
    if key in ("material.density_ratio", "inlet.concentration.value") and case.material.species is not None:
        raise InputError(f"--wrt/--fit {key}: case '{case.name}' lists its species (material.species): use "
                         "material.species.<name>.density or inlet.concentration.values.<name>.")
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
    m = SPECIES_DENSITY.match(key)
    if m is not None:
        return float(next(s.density for s in case.material.species if s.name == m.group(1)))
    m = SPECIES_FRACTION.match(key)
    if m is not None:
        return float(case.inlet.concentration.values[m.group(1)])
    node = case
    for part in key.split("."):
        node = getattr(node, part)
    return float(node)


def with_values(case: Case, values: dict[str, float]) -> Case:
    """The case with the parameters ``values`` (key -> value), validated again (bounds, scene rules); a
    species' inlet fraction moves the reference's (the remainder) the other way."""
    data = case.model_dump(mode="json")
    for key, v in values.items():
        m = SPECIES_DENSITY.match(key)
        if m is not None:
            next(s for s in data["material"]["species"] if s["name"] == m.group(1))["density"] = float(v)
            continue
        node = data
        *path, last = key.split(".")
        for part in path:
            node = node[part]
        node[last] = float(v)
        if SPECIES_FRACTION.match(key):
            ref = case.mixture().names[0]
            node[ref] = 1.0 - math.fsum(x for n, x in node.items() if n != ref)
    return case_from_dict(data, f"case '{case.name}' with {', '.join(f'{k} = {v:.10g}' for k, v in values.items())}")


def bounds(key: str) -> tuple[float, float, bool, bool]:
    """(lower, upper, lower_open, upper_open) of ``key`` from the schema's constraints (±inf when none)."""
    from pydantic import BaseModel

    if SPECIES_DENSITY.match(key):
        return 0.0, math.inf, True, False
    if SPECIES_FRACTION.match(key):
        return 0.0, 1.0, False, False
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


def ratio_names(n: int) -> tuple[str, ...]:
    """The law names of the solved species' density ratios (Laws.ratios): r, r2, r3, ... (the binary's r)."""
    return species_fields(n, "r")


def law_names(params) -> tuple[str, ...]:
    """The Laws attributes the parameters set (each once): ``params`` Parameters, or keys of PARAMETERS."""
    params = [PARAMETERS[p] if isinstance(p, str) else p for p in params]
    return tuple(dict.fromkeys(n for p in params for n in p.laws))
