"""The monolithic finite-element solver (dolfinx 0.11) on the mapped domain (x, y/h(x)).

Discretisation (what the discrete equations are):
discretisation.py (the choices of one problem, passed whole), mesh.py (the mapped rectangle
as a dolfinx mesh), forms.py (weak forms from named terms), box.py (the species equation as
finite volumes in xi, the default), quadrature.py (the custom ufl measures), inlet_grid.py
(the discrete inlet column and cells placed where the inlet profile bends), columns.py (h(x)
through the column extension T), parameters.py (parameters as Constants or fields),
problem.py (one discrete problem: forms, boundary data, parameters).

Solution (how they are solved): newton.py (the Newton solver), with operator.py (the reduced
Jacobian applied matrix free, in an explicit mode), lagging.py (when to refactorise), limiter.py
(what a step may do) and stopping.py (when a stage has converged or stagnated); strategy.py
(starts, mesh sequencing, continuation) with predictor.py (its tangent predictor) and states.py
(states as snapshots and starts).

Measurement and output: diagnostics.py (column integrals), fields.py (ParaView output, nodal
arrays), sensitivity.py (exact derivatives), solve.py (a case in, a Solution out).

It imports the model layer (chutefem/model/), never marching/: the marching start of a coupled
case arrives as a Solution from the layer above (runs/dispatch.marching_start).
"""
