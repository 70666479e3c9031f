"""The monolithic finite-element solver (dolfinx 0.11) on the mapped domain (x, y/h(x)).

mesh.py (gmsh, columns), forms.py (weak forms from named terms), box.py (the
species equation as finite volumes in xi, the default for the paper transport),
quadrature.py (the custom ufl measures of both), inlet_grid.py (cells across the
layer placed where the inlet profile bends), columns.py (h(x) through the column
extension T), newton.py (SNES on the reduced system) and stopping.py (when a Newton
stage has converged or stagnated), problem.py (one discrete problem), strategy.py
(mesh sequencing and continuation) and predictor.py (its tangent predictor),
fields.py (ParaView output, nodal arrays), solve.py (a case in, a Solution out).

It imports the model layer (chutefem/model/), never marching/: the marching
start of a coupled case arrives as a Solution from the layer above
(runs/dispatch.marching_start).
"""
