"""The paper's model does not conserve the heavy flux (docs/model.md): the FEM must reproduce the
drift the model predicts, i.e. the drift of a converged solution of the same model. The model's
drift is taken from a fine marching solve (an independent discretisation: nxi 400 graded 10,
rtol 1e-8, conftest.fine_marching_reference; it converges at order ~1.9 in nxi)."""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
import pytest
from conftest import solve_fem

from chutefem.fem.diagnostics import Columns
from chutefem.loading import load_case


def _drift(q_H) -> float:
    return float(np.max(np.abs(np.asarray(q_H) / q_H[0] - 1.0)))


@pytest.mark.slow
def test_species_flux_drift_equals_model_prediction(fine_marching_reference, figures):
    """The paper's model does not conserve the heavy flux: the FEM (250 x 200 graded) reproduces the drift of a
    converged solution.

    Default case; the model's drift from the marching reference at nxi 400 graded 10. Both
    are discretisation-determined figures: pinned."""
    model = _drift(fine_marching_reference[2].q_H)  # (problem, result, profiles)
    case = load_case(None, ["numerics.nx=250", "numerics.nxi=200", "numerics.surface_grading=10",
                            "numerics.inlet_grading=10"])
    nw, _ = solve_fem(case)
    fem = _drift(Columns(nw.problem).integrals(nw.x)["q_H"])
    figures.pin("heavy-flux drift max |q_H / q_H(0) - 1|: marching nxi 400, FEM 250 x 200", [model, fem])
    figures.pin("FEM - marching", fem - model)
