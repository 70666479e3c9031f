"""The model layer: what every discretisation shares, written once.

physics.py (constitutive laws, numpy and UFL), closures.py (the discrete closures
both solvers use: Bernoulli function, exclusion flux and its Peclet number, the
surface trace, the overburden sum, y_com), quadrature.py and grading.py (1D rules
and geometric cell grading, numpy), inlet.py (inlet profiles and fluxes),
bagnold.py (the monodisperse closed form), kinematics.py (prescribed flows),
limits.py (the fully developed states). No solver, mesh or file code lives here.
"""
