"""From a validated case to its frozen model: the one place that reads the schema for the physics.

``build_model`` reads a case's inlet tables once, evaluates the fluxes its inlet carries and a
segregation scene's prescribed flow, and returns the :class:`~chutefem.model.chute.ChuteModel`
that the solvers and the summary share. The model layer (chutefem/model/) never sees the schema.
"""

from __future__ import annotations

from .model.chute import ChuteModel
from .model.inlet import (
    InletState,
    MixtureTable,
    TableProfile,
    bagnold_velocity_profile,
    linear_velocity,
    uniform_fraction,
)
from .model.kinematics import frozen_flow
from .model.mixture import Mixture
from .schema import SUM_TOLERANCE, Case
from .tables import read_mixture_table, read_table


def inlet_of(case: Case) -> InletState:
    """The inlet data of ``case`` (its tables read here)."""
    h0, ub = case.inlet.height, case.base.slip_velocity
    vel, conc = case.inlet.velocity, case.inlet.concentration
    if vel.profile == "linear":
        u = linear_velocity(vel.mean, ub, h0)
    elif vel.profile == "bagnold":
        u = bagnold_velocity_profile(vel.mean, ub, h0)
    else:
        u = TableProfile(read_table(vel.file, "u", 0.0, float("inf")))
    mixture = case.mixture()
    fractions = None if conc is None else inlet_fractions(conc, mixture, case.material.species is not None)
    return InletState(h0=h0, u=u, fractions=fractions, slip=ub, velocity_shape=vel.profile, mean=vel.mean,
                      fraction_shape=None if conc is None else conc.profile)


def inlet_fractions(conc, mixture: Mixture, listed: bool) -> tuple:
    """The solved species' inlet fraction profiles: the binary shortcut's heavy fraction (``value`` or a
    (y, f) table), or, for a species list (``listed``), each solved species' ``values`` entry or its
    column of the mixture table."""
    if not listed:
        return (uniform_fraction(conc.value) if conc.profile == "uniform"
                else TableProfile(read_table(conc.file, "f", 0.0, 1.0)),)
    if conc.profile == "uniform":
        return tuple(uniform_fraction(conc.values[name]) for name in mixture.solved)
    table = MixtureTable(read_mixture_table(conc.file, mixture.names, SUM_TOLERANCE))
    return tuple(table.fraction(i) for i in range(1, len(mixture.names)))


def build_model(case: Case) -> ChuteModel:
    """The model of ``case``; NoSteadyFlowError (an InputError) outside the flowing window, where
    the case has no steady state to model."""
    case.check_flowing_window()
    laws, inlet = case.laws(), inlet_of(case)
    Q, Q_species = inlet.fluxes(laws)
    kinematics = None
    if case.scene == "segregation":
        p = case.flow
        kinematics = frozen_flow(laws, inlet, p.kind, case.base.slip_velocity, p.shear_rate, p.slip_fraction)
    return ChuteModel(scene=case.scene, transport=case.model.transport, laws=laws, inlet=inlet, Q=Q,
                      Q_species=Q_species, length=case.chute.length, mixture=case.mixture(), kinematics=kinematics,
                      surface_closure=case.surface_closure)
