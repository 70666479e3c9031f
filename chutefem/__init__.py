"""chutefem: steady 2D finite-element solver for dense binary granular chute flows.

Layers, from the bottom up: ``physics`` (constitutive laws), ``config`` (case
files), ``inlet`` / ``kinematics`` / ``limits`` (data and exact states),
``fem`` and ``marching`` (discretisations and solution strategies),
``output`` / ``workflows`` / ``cli`` (I/O and commands).
"""

__version__ = "0.1.0"
