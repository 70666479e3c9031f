"""Marching solver: x is time-like, a finite-volume column in xi = y/h(x) per station.

An independent cross-check of the FEM solver (a different discretisation of the
same model, docs/model.md): it imports the model layer (chutefem/model/), never fem/.
Layers, from the bottom up:

- ``grid``      the xi cells (optionally graded toward the free surface) and their
                difference / quadrature weights;
- ``fluxes``    the Peclet integral of the segregation-diffusion face flux (the flux
                itself is model/closures.py's exclusion Scharfetter-Gummel flux);
- ``column``    the discrete equations of one station (residual of a scene);
- ``problem``   from a case to the discrete problem: a column and its inlet station;
- ``jacobian``  exact sparse Jacobian by complex-step differentiation with a
                column colouring (no finite differences, no trial increments);
- ``stepper``   BDF2 in x (implicit Euler first step), Newton, step control;
- ``fields``    derived fields on the cell centres, base and surface (fields.vtu, fieldfile.py);
- ``solve``     a case in, a Solution out (``--method marching``);
- ``baseline``  the paper's Algorithm 1 re-implemented, a clearly labelled
                baseline (``--method baseline``), also a Solution.

numpy/scipy only: no dolfinx import anywhere in this package.
"""
