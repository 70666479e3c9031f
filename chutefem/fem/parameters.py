"""Case parameters held as fields of the weak forms, so that the forms can be differentiated in them.

UFL treats a ``fem.Constant`` as independent of differentiation, so a parameter p that a
derivative dR/dp is wanted for is a ``fem.Function`` on a DG0 space, equal to p in every cell,
placed into the laws (forms.with_parameters). Then ``ufl.derivative(F, p_field, one)``, ``one``
a DG0 Function equal to 1, is the linear form dR/dp. The mass flux Q the constraint imposes is
such a field too (it moves with the inlet data, phi and r). Values change by assignment (a
calibration updates them between solves): no form is rebuilt or recompiled.

The fields exist only in a problem built for differentiation (``ChuteProblem(parameters=...)``);
every other law parameter is a ``fem.Constant`` (held_constants), so that the compiled kernels do
not depend on any parameter's value: a sweep in theta, mu_s, ... compiles its forms once.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx)
from dolfinx import fem
from petsc4py import PETSc

from ..model.physics import Laws
from ..parameters import PARAMETERS, law_names
from . import forms

RHEOLOGY = ("mu_s", "mu_m", "I0")
LAW_PARAMETERS = law_names(PARAMETERS)  # the Laws attributes a case parameter sets


def held_constants(mesh, laws: Laws, exclude=()) -> dict:
    """A ``fem.Constant`` per law parameter (LAW_PARAMETERS) not in ``exclude``, valued from ``laws``."""
    return {n: fem.Constant(mesh, PETSc.ScalarType(law_value(laws, n))) for n in LAW_PARAMETERS if n not in exclude}


def law_value(laws: Laws, name: str) -> float:
    """The value of the law parameter ``name`` (a Laws field, one of its rheology's, or a solved
    species' density ratio r, r2, ...: forms.ratio_index)."""
    k = forms.ratio_index(name)
    if k is not None:
        return laws.ratios[k]
    return getattr(laws.rheology, name) if name in RHEOLOGY else getattr(laws, name)


class ParameterFields:
    """DG0 fields, one per name (law parameters and "Q"), on ``mesh``."""

    def __init__(self, mesh, names):
        self.V0 = fem.functionspace(mesh, ("DG", 0))
        self.fields = {n: fem.Function(self.V0, name=f"parameter_{n}") for n in names}
        self._one = None

    def __contains__(self, name) -> bool:
        return name in self.fields

    def set(self, name: str, value: float) -> None:
        self.fields[name].x.array[:] = value

    def value(self, name: str) -> float:
        a = self.fields[name].x.array
        return float(a[0]) if a.size else float("nan")  # every cell holds the same value

    @property
    def one(self):
        """The direction of a derivative: a DG0 field equal to 1."""
        if self._one is None:
            self._one = fem.Function(self.V0, name="one")
            self._one.x.array[:] = 1.0
        return self._one

    def laws(self, laws: Laws) -> Laws:
        """``laws`` with its parameters among the fields (not Q) replaced by them, values set from it."""
        names = [n for n in self.fields if n != "Q"]
        for n in names:
            self.set(n, law_value(laws, n))
        return forms.with_parameters(laws, **{n: self.fields[n] for n in names})

    def set_laws(self, laws: Laws) -> None:
        """Assign the values of ``laws`` (floats) to the fields of the law parameters."""
        for n in self.fields:
            if n != "Q":
                self.set(n, law_value(laws, n))
