"""The model layer: what every discretisation shares, written once.

physics.py (constitutive laws, numpy and UFL), inlet.py (inlet profiles and
fluxes), bagnold.py (the monodisperse closed form), kinematics.py (prescribed
flows), limits.py (the fully developed states). No solver, mesh or file code
lives here.
"""
