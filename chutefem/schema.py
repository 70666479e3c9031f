"""The case schema: every block of a case file as a frozen, validated pydantic model.

A case is data, checked up front: every block is a frozen pydantic model that
forbids unknown keys, so a misspelt option fails at once with its key path.
Types are strict (a quoted "25" is not a number, a number is not a name; an
integer is accepted where a float is meant) and numbers finite. Defaults and
their sources are in docs/model.md; every field's description is what
docs/case-reference.md shows (``python -m chutefem.casedoc`` writes that page
from this schema). Scene rules (which blocks a scene uses) are checked here too,
so a solver never sees a case it cannot honour. Reading files into a Case is
loading.py's.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from .errors import NoSteadyFlowError
from .model.mixture import Mixture
from .model.physics import DEFAULT_SHEAR_RATE_FLOOR, Laws, Rheology, flowing_window_deg
from .tables import read_mixture_table, read_table

MU_S_DEFAULT = math.tan(math.radians(20.16))
MU_M_DEFAULT = math.tan(math.radians(37.65))
PHI_MAX = 0.74  # densest sphere packing
MAX_SPECIES = 8
SUM_TOLERANCE = 1e-9  # inlet fractions must sum to 1 within this

Scene = Literal["flow", "segregation", "coupled"]

# The coupled scene's mesh defaults, chosen from benchmarks/equal_accuracy.py (docs/benchmarks.md,
# "Cost at equal accuracy"): under a receding free surface the accuracy is set by the cells across
# the layer and their grading towards the surface, so 125 x 50 cells graded 10 in xi and in x are
# 5-10x more accurate in h than 250 x 25 uniform at the same unknowns and cost. The flow and
# segregation scenes have no such layer (graded cells there are less accurate in the Bagnold far
# field) and keep the Numerics defaults.
COUPLED_NUMERICS = {"nx": 125, "nxi": 50, "surface_grading": 10.0, "inlet_grading": 10.0}


class _Block(BaseModel):
    # strict: no string-to-number (or number-to-string, or 1-to-true) coercion; an int for a float stays
    # accepted (pydantic's strict mode allows it). allow_inf_nan: the Python API gets the same finiteness
    # rule that yaml_strict applies to files.
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, strict=True, allow_inf_nan=False)


class Chute(_Block):
    """The incline (lengths in grain diameters d)."""

    theta_deg: float = Field(
        25.0, gt=0.0, lt=90.0,
        description="inclination theta in degrees; a steady flow needs it inside the flowing window set by "
        "mu_s, mu_m and a (20.16-37.65 deg for the defaults)",
    )
    # The upper bound refuses a mistyped length (1e30 ends in Newton failures far down the chute,
    # with advice that does not apply) before any solve; 1e7 d is 10 km of millimetre grains.
    length: float = Field(
        1000.0, gt=0.0, le=1e7, description="chute length L in grain diameters, in (0, 1e7]"
    )


class Species(_Block):
    """One species of a mixture: equal-size grains that differ from the others only in density."""

    name: str = Field(
        pattern=r"^[A-Za-z][A-Za-z0-9_]*$", max_length=40,
        description="species name (a letter, then letters, digits or _): names its outputs (ycom_<name>, f_<name>)",
    )
    density: float = Field(
        gt=0.0, description="density > 0, in any unit: only the ratios to the lightest species' density enter",
    )


class Material(_Block):
    """The grains: mu(I) rheology, diffusion and drag (sources of the defaults: docs/model.md)."""

    density_ratio: float | None = Field(
        None, ge=1.0, description="rho_H/rho_L, >= 1 (binary scenes; default 2.0): the shortcut for the species "
        "list [L, H] of densities 1 and density_ratio"
    )
    species: list[Species] | None = Field(
        None, description=f"a mixture of 2 to {MAX_SPECIES} species, each {{name, density}} (docs/model.md, "
        "Mixtures of N species); instead of density_ratio",
    )
    solids_fraction: float = Field(0.58, gt=0.0, le=PHI_MAX, description="solids fraction phi in (0, 0.74]")
    mu_s: float = Field(
        MU_S_DEFAULT, gt=0.0, description="static friction mu_s of mu(I), below mu_m (default tan 20.16 deg)"
    )
    mu_m: float = Field(MU_M_DEFAULT, gt=0.0, description="limiting friction mu_m of mu(I) (default tan 37.65 deg)")
    I0: float = Field(0.434, gt=0.0, description="rheology constant I0 of mu(I)")
    a: float = Field(
        0.0, ge=0.0, lt=10.0, description="stress anisotropy a: P = sigma_yy (1 - a tan theta); needs a tan theta < 1"
    )
    b: float = Field(0.041, gt=0.0, description="diffusion constant b: D = b gd d^2")
    c: float = Field(
        3.0, gt=0.0, description="drag coefficient c of the segregation velocity (Stokes: 3; the paper gives none)"
    )

    @model_validator(mode="after")
    def _friction_order(self):
        if not self.mu_s < self.mu_m:
            raise ValueError(
                f"mu_s = {self.mu_s:g} must be smaller than mu_m = {self.mu_m:g} "
                "(mu(I) rises from mu_s at I = 0 to mu_m as I -> infinity)"
            )
        return self

    @model_validator(mode="after")
    def _species_list(self):
        sp = self.species
        if sp is None:
            return self
        if self.density_ratio is not None:
            raise ValueError("material.species and material.density_ratio are both given: density_ratio is the "
                             "shortcut for a binary [L, H]; keep one of them (a species list sets every density)")
        if not 2 <= len(sp) <= MAX_SPECIES:
            raise ValueError(f"material.species lists {len(sp)} species: a mixture has 2 to {MAX_SPECIES} "
                             "(one species: use scene 'flow')")
        names = [s.name for s in sp]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"material.species: the name {twice[0]!r} is given twice; every species needs its "
                             "own name")
        return self

    def mixture(self) -> Mixture:
        """The species of a scene with species: the list, or the density_ratio shortcut [L, H]."""
        if self.species is not None:
            return Mixture.of_densities([s.name for s in self.species], [s.density for s in self.species])
        return Mixture.binary(self.density_ratio)



class VelocityInlet(_Block):
    """Inlet velocity u0(y): linear u_b + 2 (U - u_b) y/h0, Bagnold-shaped with mean U, or a table
    (CSV of y,u; a monotone PCHIP interpolant through it)."""

    profile: Literal["linear", "bagnold", "table"] = Field("linear", description="linear | bagnold | table")
    mean: float | None = Field(None, gt=0.0, description="mean inlet velocity U > 0 (linear, bagnold; default 5)")
    file: Path | None = Field(None, strict=False, description="CSV of y,u (profile: table), relative to the case file")

    _absolute_file = field_validator("file")(lambda cls, v, info: _resolve(v, info) if v is not None else v)

    @model_validator(mode="before")
    @classmethod
    def _defaults(cls, data: Any):
        if isinstance(data, dict) and data.get("profile", "linear") in ("linear", "bagnold"):
            data = {"mean": 5.0, **data}
        return data

    @model_validator(mode="after")
    def _consistent(self):
        if self.profile == "table":
            if self.file is None:
                raise ValueError("profile 'table' needs 'file: <CSV with columns y,u>'")
            if self.mean is not None:
                raise ValueError("'mean' is not used with profile 'table' (the table sets the profile): remove it")
            read_table(self.file, "u", 0.0, math.inf)
        elif self.file is not None:
            raise ValueError(f"'file' is only used with profile 'table', not '{self.profile}': remove it")
        return self


class ConcentrationInlet(_Block):
    """Inlet fractions, scenes with species only: the binary's heavy fraction f0(y) (uniform f_T or a
    table, CSV of y,f), or with material.species every species' fraction (uniform ``values`` or a
    table, CSV of y and one column per species)."""

    profile: Literal["uniform", "table"] = Field("uniform", description="uniform | table")
    value: float | None = Field(
        None, ge=0.0, le=1.0,
        description="inlet heavy fraction f_T (profile uniform, density_ratio; default 0.5), strictly inside (0, 1)",
    )
    values: dict[str, float] | None = Field(
        None, description="inlet fraction of every species by name, each >= 0, summing to 1 (profile uniform, "
        "material.species)",
    )
    file: Path | None = Field(
        None, strict=False, description="CSV of y,f (density_ratio) or of y and one column per species named in its "
        "header, rows summing to 1 (material.species); profile table, relative to the case file",
    )

    _absolute_file = field_validator("file")(lambda cls, v, info: _resolve(v, info) if v is not None else v)

    @model_validator(mode="before")
    @classmethod
    def _defaults(cls, data: Any):
        if isinstance(data, dict) and data.get("profile", "uniform") == "uniform" and "values" not in data:
            data = {"value": 0.5, **data}
        return data

    @model_validator(mode="after")
    def _consistent(self):
        if self.profile == "table":
            if self.file is None:
                raise ValueError("profile 'table' needs 'file: <CSV with columns y,f, or y and one per species>'")
            if self.value is not None or self.values is not None:
                raise ValueError("'value' and 'values' are not used with profile 'table': remove them")
            return self
        if self.file is not None:
            raise ValueError("'file' is only used with profile 'table', not 'uniform': remove it")
        if self.value is not None and self.values is not None:
            raise ValueError("'value' (the binary's heavy fraction) and 'values' (every species' fraction) are both "
                             "given: keep one")
        if self.value in (0.0, 1.0):
            raise ValueError(
                f"value = {self.value:g} is a single species, not a mixture: use 0 < value < 1, "
                "or scene 'flow' for a monodisperse layer"
            )
        if self.values is not None:
            _check_fractions(self.values)
        return self


def _check_fractions(values: dict[str, float]) -> None:
    """Uniform inlet fractions by species: each in [0, 1], summing to 1 within SUM_TOLERANCE."""
    for name, v in values.items():
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"values.{name} = {v!r}: a fraction lies in [0, 1]")
    total = math.fsum(values.values())
    if abs(total - 1.0) > SUM_TOLERANCE:
        raise ValueError(f"values sum to {total!r}, not 1 (within {SUM_TOLERANCE:g}): the fractions of every "
                         "species together fill the layer")


class Inlet(_Block):
    """The inflow at x = 0: layer height h0, velocity and (binary scenes) heavy fraction."""

    height: float = Field(25.0, gt=0.0, description="inlet layer height h0 > 0 (grain diameters)")
    velocity: VelocityInlet = VelocityInlet()
    concentration: ConcentrationInlet | None = None


class Base(_Block):
    """The base y = 0."""

    slip_velocity: float = Field(0.0, ge=0.0, description="basal slip velocity u_b >= 0")


class PrescribedFlow(_Block):
    """Kinematics of a segregation scene (docs/model.md, Scenes)."""

    kind: Literal["fully_developed", "uniform_shear"] = Field(
        "fully_developed", description="fully_developed | uniform_shear"
    )
    shear_rate: float | None = Field(
        None, gt=0.0, description="uniform shear rate gd0 > 0 (uniform_shear; default: the inlet's mean shear rate)"
    )
    slip_fraction: float | None = Field(
        None, ge=0.0, lt=1.0, description="u_b as a fraction of the inlet free-surface velocity, in [0, 1)"
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.kind == "fully_developed" and (self.shear_rate is not None or self.slip_fraction is not None):
            raise ValueError(
                "shear_rate and slip_fraction belong to kind 'uniform_shear'; a fully developed flow "
                "takes its slip from base.slip_velocity"
            )
        return self


class ModelOptions(_Block):
    """Which form of the model is solved (docs/model.md, Transport)."""

    transport: Literal["paper", "conservative"] = Field(
        "paper",
        description="paper (v_y neglected, non-conservative species equation, as in the paper) | "
        "conservative (v_y from continuity, conservative species equation, h from the volume flux)",
    )


class Numerics(_Block):
    """Discretisation and solver settings (docs/numerics.md). nx, degree, supg, species_scheme and
    inlet_grading are the FEM's; rtol, dx and surface_closure the marching solver's; the rest are shared."""

    nx: int = Field(250, ge=2, le=100_000, description="cells along the chute, >= 2 (scene coupled: 125)")
    nxi: int = Field(
        25, ge=2, le=10_000, description="cells across the layer (FEM and marching), >= 2 (scene coupled: 50)"
    )
    degree: int = Field(1, ge=1, le=2, description="Lagrange degree of the FEM fields, 1 or 2")
    supg: bool = Field(
        False, description="SUPG stabilisation of the x-transport (FEM; off by default, see docs/numerics.md)"
    )
    species_scheme: Literal["auto", "box", "galerkin"] = Field(
        "auto",
        description="FEM species equation across the layer: box (vertex-centred finite volumes in xi, "
        "fem/box.py; degree 1; with the conservative transport only with species_x euler) | galerkin "
        "(logit Galerkin) | auto (box where it applies)",
    )
    surface_closure: Literal["trace", "zero_flux"] = Field(
        "trace",
        description="marching, coupled scene, paper transport: how grains leave a receding free surface "
        "(docs/surface-closure.md): trace (conservative mesh motion, heavy grains leave from a packed top "
        "cell) | zero_flux (non-conservative upwind mesh motion, grains leave with the top cell's value); "
        "both converge to the same solution",
    )
    species_x: Literal["euler", "galerkin"] = Field(
        "euler",
        description="FEM box scheme along x (docs/numerics.md): euler (backward Euler, the species equation of "
        "node column i from its upstream cell: causal and monotone, first order in x; converges on the stiff "
        "cases) | galerkin (central in x, second order, not monotone: folds above r ~ 4.8, kept for comparison)",
    )
    species_unknown: Literal["fraction", "logit"] = Field(
        "fraction",
        description="FEM box scheme, the nodal species unknown: fraction (f itself; the monotone scheme keeps it "
        "in [0, 1]) | logit (g = logit f, which saturates where the surface is depleted; kept for comparison)",
    )
    surface_grading: float = Field(
        1.0, ge=1.0, le=100.0, description="ratio of the base-most to the surface-most cell height in xi, >= 1 "
        "(1: uniform; scene coupled: 10, which resolves the layer under a receding free surface)"
    )
    inlet_grading: float = Field(
        1.0, ge=1.0, le=10_000.0,
        description="FEM: ratio of the outlet-most to the inlet-most cell length along x, >= 1 (1: uniform; "
        "scene coupled: 10)",
    )
    resolve_inlet: bool = Field(
        True, description="FEM: move cells across the layer to where the inlet profile bends when the "
        "graded cells miss its mass flux by more than 1e-4 (fem/inlet_grid.py; linear inlets: no change)",
    )
    cross_check: bool = Field(
        True, description="FEM, coupled scene: compare the result with the marching solution on the same cells "
        "across the layer (summary.json marching_difference, a warning beyond the documented difference; "
        "runs/crosscheck.py); false saves that marching solve (~1-2 s at nxi 50) in sweeps",
    )
    rtol: float = Field(1e-6, gt=0.0, lt=1.0, description="marching step-error tolerance (adaptive stepping)")
    dx: float | None = Field(None, gt=0.0, description="fixed marching step (unset: adaptive with rtol)")
    newton_rtol: float = Field(1e-10, gt=0.0, lt=1.0, description="Newton relative residual tolerance")
    newton_max_it: int = Field(
        50, ge=1, le=1000, description="Newton iterations per stage (continuation step, mesh level)"
    )
    shear_rate_floor: float = Field(
        DEFAULT_SHEAR_RATE_FLOOR, gt=0.0, le=1e-2,
        description="delta in |gd| -> sqrt(gd^2 + delta^2), the model's only regularisation",
    )
    mesh: Path | None = Field(
        None, strict=False,
        description="a gmsh file (.msh) with the grid to solve on, cells aligned in columns (meshes/README.md), "
        "relative to the case file; it sets nx, nxi and the gradings, which may then only repeat the file's values",
    )

    petsc_options: dict[str, bool | int | float | str] = Field(
        default_factory=dict,
        description="FEM: PETSc options of the Newton solver, name (without '-' and prefix, e.g. "
        "mat_mumps_icntl_14) -> a number, true/false or a word; merged over the defaults of "
        "chutefem/fem/newton.py (PETSC_OPTIONS) under the solver's prefix (docs/numerics.md). "
        "Newton's tolerance and iteration cap are numerics.newton_rtol and newton_max_it",
    )

    _absolute_mesh = field_validator("mesh")(lambda cls, v, info: _resolve(v, info) if v is not None else v)

    def __hash__(self) -> int:  # a frozen block stays hashable with its one mapping
        return hash(tuple((k, tuple(sorted(v.items())) if isinstance(v, dict) else v)
                          for k, v in self.__dict__.items()))

    @field_validator("petsc_options")
    @classmethod
    def _petsc_option_names(cls, opts: dict) -> dict:
        """Plain option names (PETSc's spelling, no leading '-', no prefix); the two options the case
        already sets refused with the key to use instead."""
        own = {"snes_rtol": "numerics.newton_rtol", "snes_max_it": "numerics.newton_max_it"}
        for name in opts:
            if name in own:
                raise ValueError(f"petsc_options: '{name}' is set by {own[name]}: write that key instead")
            if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
                raise ValueError(f"petsc_options: '{name}' is not a PETSc option name: write it as PETSc "
                                 "spells it without the leading '-' and without a prefix (e.g. ksp_rtol, "
                                 "mat_mumps_icntl_7)")
        return opts

    @model_validator(mode="before")
    @classmethod
    def _grid_of_mesh_file(cls, data: Any, info: ValidationInfo):
        """With a mesh file, nx, nxi and the gradings are the file's: given values must agree."""
        if not isinstance(data, dict) or data.get("mesh") is None or not isinstance(data["mesh"], str | Path):
            return data
        from .grids import read_msh

        grid = read_msh(_resolve(Path(data["mesh"]), info))
        found = {"nx": grid.nx, "nxi": grid.nxi, "surface_grading": grid.surface_grading,
                 "inlet_grading": grid.inlet_grading}
        for key, value in found.items():
            given = data.get(key)
            if isinstance(given, int | float) and not math.isclose(given, value, rel_tol=1e-6):
                raise ValueError(
                    f"numerics.{key} = {given!r} but the mesh file {data['mesh']} has {key} = {value:.6g}: the file "
                    f"decides the grid; remove numerics.{key} (or give the file's value)"
                )
        return {**data, **found}


class Case(_Block):
    name: str = Field(
        "rho2_theta25", pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$", max_length=120,
        description="case name, used for the output folder (letters, digits, _ . + -)",
    )
    scene: Scene = Field(
        "coupled", description="flow (monodisperse: u, h) | segregation (f on a prescribed flow) | coupled (u, f, h)"
    )
    chute: Chute = Chute()
    material: Material = Material()
    inlet: Inlet = Inlet()
    base: Base = Base()
    flow: PrescribedFlow | None = Field(None, description="prescribed kinematics (scene segregation only)")
    model: ModelOptions = ModelOptions()
    numerics: Numerics = Numerics()

    @model_validator(mode="before")
    @classmethod
    def _scene_defaults(cls, data: Any):
        """Fill scene-dependent defaults so that a minimal file is a complete case."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        scene = data.get("scene", "coupled")
        if scene in ("segregation", "coupled"):
            inlet = dict(data.get("inlet") or {})
            inlet.setdefault("concentration", {})
            data["inlet"] = inlet
            mat = dict(data.get("material") or {})
            if mat.get("species") is None:
                mat.setdefault("density_ratio", 2.0)
            data["material"] = mat
        if scene == "segregation":
            data.setdefault("flow", {})
        num = data.get("numerics")
        if scene == "coupled" and (num is None or isinstance(num, dict)) and (num or {}).get("mesh") is None:
            data["numerics"] = {**COUPLED_NUMERICS, **(num or {})}
        return data

    @model_validator(mode="after")
    def _scene_rules(self):
        s = self.scene
        if s == "flow":
            if self.inlet.concentration is not None:
                raise ValueError("scene 'flow' is monodisperse and has no f field: remove inlet.concentration")
            r = self.material.density_ratio
            if r is not None and r != 1.0:
                raise ValueError(
                    f"scene 'flow' is monodisperse but material.density_ratio = {r:g}: "
                    "remove it (or set 1), or use scene 'coupled' for a binary mixture"
                )
            if self.material.species is not None:
                raise ValueError("scene 'flow' is monodisperse but material.species lists a mixture: remove it, or "
                                 "use scene 'coupled' (or 'segregation') for a mixture")
        else:
            self._check_inlet_fractions()
            self._check_species_numerics()
        if s != "segregation" and self.flow is not None:
            raise ValueError(f"block 'flow' (prescribed kinematics) is only used by scene 'segregation', not '{s}'")
        if self.base.slip_velocity >= self.inlet_mean_velocity_or_inf():
            raise ValueError(
                f"base.slip_velocity = {self.base.slip_velocity:g} must be below the inlet mean velocity "
                f"{self.inlet.velocity.mean:g}"
            )
        uniform_shear = self.flow is not None and self.flow.kind == "uniform_shear"
        if uniform_shear and self.flow.slip_fraction and self.base.slip_velocity:
            raise ValueError(
                "both flow.slip_fraction and base.slip_velocity are set: a uniform-shear flow takes its slip "
                "from slip_fraction only; remove base.slip_velocity"
            )
        if self.numerics.species_scheme == "box" and not self._box_applies():
            raise ValueError(
                "numerics.species_scheme = box needs a species field and degree 1 (it is a finite-volume scheme "
                "on the Q1 nodes), and with model.transport = conservative numerics.species_x = euler (its "
                f"control-volume continuity is backward Euler in x); this case has scene {self.scene}, "
                f"model.transport = {self.model.transport}, numerics.degree = {self.numerics.degree}, "
                f"numerics.species_x = {self.numerics.species_x}: use species_scheme auto"
            )
        if self.numerics.mesh is not None:
            from .grids import read_msh

            span = read_msh(self.numerics.mesh).length
            if not math.isclose(span, self.chute.length, rel_tol=1e-9):
                raise ValueError(
                    f"the mesh file {self.numerics.mesh.name} spans x in [0, {span:g}] but chute.length = "
                    f"{self.chute.length:g}: make the mesh for this chute (chutefem mesh CASE) or set chute.length"
                )
        if self.numerics.surface_closure != "trace" and (s != "coupled" or self.model.transport != "paper"):
            raise ValueError(
                f"numerics.surface_closure = {self.numerics.surface_closure} only applies to scene coupled with "
                f"model.transport = paper (grains crossing a moving free surface); this case has scene {s}, "
                f"model.transport = {self.model.transport}, where nothing crosses the surface: remove the key"
            )
        if self.material.a * math.tan(math.radians(self.chute.theta_deg)) >= 1.0:
            raise ValueError(
                f"material.a = {self.material.a:g} with theta = {self.chute.theta_deg:g} deg gives "
                "1 - a tan(theta) <= 0: a non-positive pressure. Use a < 1/tan(theta)"
            )
        return self

    def _check_inlet_fractions(self) -> None:
        """The inlet fractions fit the species: a binary's value or (y, f) table, or one fraction (or
        table column) for every species of material.species."""
        conc, species = self.inlet.concentration, self.material.species
        if species is None:
            if conc.values is not None:
                raise ValueError("inlet.concentration.values gives every species' fraction, but the case has no "
                                 "material.species (its density_ratio is a binary): use inlet.concentration.value "
                                 "(the heavy fraction), or list the species in material.species")
            if conc.profile == "table":
                try:
                    read_table(conc.file, "f", 0.0, 1.0)
                except ValueError as exc:
                    raise ValueError(f"inlet.concentration.file: {exc}") from None
            return
        names = [sp.name for sp in species]
        if conc.profile == "table":
            try:
                read_mixture_table(conc.file, names, SUM_TOLERANCE)
            except ValueError as exc:
                raise ValueError(f"inlet.concentration.file: {exc}") from None
            return
        if conc.values is None:
            raise ValueError(f"inlet.concentration.values is needed with material.species: give the fraction of "
                             f"every species, e.g. values: {{{', '.join(f'{n}: ...' for n in names)}}} "
                             "(inlet.concentration.value is the binary shortcut's heavy fraction)")
        missing = [n for n in names if n not in conc.values]
        unknown = [n for n in conc.values if n not in names]
        if missing or unknown:
            raise ValueError(f"inlet.concentration.values names {sorted(conc.values)} but material.species lists "
                             f"{names}" + (f"; missing: {', '.join(missing)}" if missing else "")
                             + (f"; not a species: {', '.join(unknown)}" if unknown else ""))

    def _check_species_numerics(self) -> None:
        """More than two species need the box scheme with f itself as the unknown: the logit-Galerkin form
        is the binary's (its logit does not generalise to N fractions summing to 1)."""
        if self.material.species is None or len(self.material.species) <= 2:
            return
        n = self.numerics
        if self.species_scheme != "box" or n.species_unknown != "fraction":
            raise ValueError(
                f"a mixture of {len(self.material.species)} species needs the FEM box scheme with f itself as the "
                "unknown (numerics.species_scheme box or auto, numerics.degree 1, numerics.species_unknown fraction; "
                "with model.transport conservative numerics.species_x euler): the logit-Galerkin scheme and the logit "
                "unknown are the binary's. This case has numerics.species_scheme = "
                f"{n.species_scheme}, numerics.degree = {n.degree}, numerics.species_unknown = {n.species_unknown}, "
                f"numerics.species_x = {n.species_x}")

    def _box_applies(self) -> bool:
        conservative_galerkin_x = self.model.transport == "conservative" and self.numerics.species_x != "euler"
        return self.numerics.degree == 1 and self.scene != "flow" and not conservative_galerkin_x

    @property
    def species_scheme(self) -> str:
        """The FEM species scheme in effect: ``numerics.species_scheme`` with auto resolved
        (box at degree 1 with a species field, except the conservative transport with species_x
        galerkin; else galerkin)."""
        chosen = self.numerics.species_scheme
        if chosen == "auto":
            return "box" if self._box_applies() else "galerkin"
        return chosen

    @property
    def surface_closure(self) -> str | None:
        """``numerics.surface_closure`` where grains cross the free surface (coupled scene, paper
        transport: the mesh motion of a moving h), else None (nothing crosses it)."""
        return self.numerics.surface_closure if self.scene == "coupled" and self.model.transport == "paper" else None

    def inlet_mean_velocity_or_inf(self) -> float:
        m = self.inlet.velocity.mean
        return math.inf if m is None else m

    # -- derived -------------------------------------------------------------
    @property
    def has_species(self) -> bool:
        return self.scene != "flow"

    def mixture(self) -> Mixture | None:
        """The species of the case (None in a flow scene): material.species, or the density_ratio
        shortcut [L, H]."""
        return self.material.mixture() if self.has_species else None

    def laws(self) -> Laws:
        m = self.material
        mixture = self.mixture()
        return Laws(
            theta=math.radians(self.chute.theta_deg),
            phi=m.solids_fraction,
            rheology=Rheology(m.mu_s, m.mu_m, m.I0),
            ratios=mixture.solved_ratios if mixture is not None else (),
            a=m.a,
            b=m.b,
            c=m.c,
            delta=self.numerics.shear_rate_floor,
        )

    def check_flowing_window(self) -> None:
        """Raise NoSteadyFlowError unless mu_s < tan/(1 - a tan) < mu_m."""
        laws = self.laws()
        rh = laws.rheology
        if rh.mu_s < laws.mu_star < rh.mu_m:
            return
        lo, hi = flowing_window_deg(rh, self.material.a)
        side = "stops (friction exceeds gravity)" if laws.mu_star <= rh.mu_s else "accelerates without bound"
        raise NoSteadyFlowError(
            f"chute.theta_deg = {self.chute.theta_deg:g} lies outside the flowing window "
            f"{lo:.2f} deg < theta < {hi:.2f} deg set by mu_s = {rh.mu_s:.4f}, mu_m = {rh.mu_m:.4f} "
            f"and a = {self.material.a:g}: there is no steady flowing state (the layer {side}). "
            "Choose an inclination inside the window or change the friction parameters."
        )


def _resolve(path: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("base_dir") if info is not None else None
    p = Path(path).expanduser()
    return p if p.is_absolute() or base is None else Path(base) / p
