"""Marching solver: x is time-like, a finite-volume column in xi = y/h(x) per station.

An independent cross-check of the FEM solver (a different discretisation of the
same model, MODEL.md). Layers, from the bottom up:

- ``grid``      the xi cells (optionally graded toward the free surface) and their
                difference / quadrature weights;
- ``fluxes``    face fluxes: shear stress, and the exponentially fitted
                (Scharfetter-Gummel) segregation-diffusion flux;
- ``column``    the discrete equations of one station (residual of a scene);
- ``problem``   from a case to the discrete problem: a column and its inlet station;
- ``jacobian``  exact sparse Jacobian by complex-step differentiation with a
                column colouring (no finite differences, no trial increments);
- ``stepper``   BDF2 in x (implicit Euler first step), Newton, step control;
- ``fields``    derived fields and the ParaView structured grid;
- ``run``       ``run_marching``: outputs of a run;
- ``paper``     ``run_paper``: the paper's algorithm, a clearly labelled baseline.

numpy/scipy only: no dolfinx import anywhere in this package.
"""
