"""The reduced Jacobian J_r = T^T J T applied without forming it anew: the context of a petsc4py
Python Mat, with an explicit mode.

J_r's rows of the Dirichlet unknowns are identity rows. Three ways to apply it, one ``mode`` at a
time, set by the solver:

* ``REDUCED``: by the assembled J_r itself (it was reduced from J at the current state: one
  product instead of three);
* ``ASSEMBLED``: T^T (J (T v)) with the full Jacobian J assembled at the current state (whose J_r
  is older: the factors precondition it);
* ``DIFFERENCES``: (F_r(x + eps v) - F_r(x)) / eps at a base point x, by the problem's residual, so
  that a Newton step that only needs products assembles no Jacobian. eps moves the largest unknown
  by STEP max(1, |x|_inf): a relative error of ~1e-7 in J_r v, far below the forcing the steps ask
  for; the perturbation leaves the Dirichlet unknowns alone (m = 0 at the surface would go negative
  under sqrt(P)).

``multTranspose`` (the adjoint solves of fem/sensitivity.py) exists in the first two modes.
"""

from __future__ import annotations

import time
from enum import Enum

import dolfinx_solver  # noqa: F401  (before petsc4py)
from petsc4py import PETSc

STEP = 1e-8  # forward-difference step: this much (times max(1, |x|_inf)) in the largest unknown


class Mode(Enum):
    REDUCED = "reduced"
    ASSEMBLED = "assembled"
    DIFFERENCES = "differences"


class ReducedJacobian:
    """Products by J_r of ``problem`` (its reduction ``problem.red``, Dirichlet rows ``bc_idx``); the
    full Jacobian's matrix is read from ``full()`` (None while a lean solver has freed it)."""

    def __init__(self, problem, full, stats):
        self.problem, self.full, self.stats = problem, full, stats
        red = problem.red
        self.mode = Mode.ASSEMBLED
        self._base_x, self._base_F, self._xp = (red.create_reduced_vector() for _ in range(3))
        self._wf = self._yf = None  # full-space work vectors, made with the first full product

    def set_mode(self, mode: Mode, x=None, F=None) -> None:
        """Apply J_r in ``mode`` from now on; DIFFERENCES needs its base point ``x`` and F_r(x)."""
        self.mode = mode
        if mode is Mode.DIFFERENCES:
            x.copy(self._base_x)
            F.copy(self._base_F)

    def mat(self):
        """A petsc4py Python Mat with this context, of J_r's sizes."""
        op = PETSc.Mat().createPython(self.problem.red.Jr.getSizes(), context=self, comm=self.problem.comm)
        op.setUp()
        return op

    def mult(self, mat, x, y):
        """y = J_r x (Dirichlet rows y = x, as the rows of J_r)."""
        red = self.problem.red
        if self.mode is Mode.DIFFERENCES:
            self._difference(x, y)
        elif self.mode is Mode.REDUCED:
            red.Jr.mult(x, y)
        else:
            wf, yf = self._work()
            red.T.mult(x, wf)
            self.full().mult(wf, yf)
            red.T.multTranspose(yf, y)
            bc = self.problem.bc_idx
            ya = y.getArray()
            ya[bc] = x.getArray(readonly=True)[bc]
            del ya

    def multTranspose(self, mat, x, y):
        """y = J_r^T x. J_r = Z (T^T J T) + E (Z zeroes the Dirichlet rows, E puts 1 on their diagonal),
        so J_r^T x = T^T J^T T (Z x) + E x."""
        red, bc = self.problem.red, self.problem.bc_idx
        if self.mode is Mode.REDUCED:
            red.Jr.multTranspose(x, y)
            return
        if self.mode is Mode.DIFFERENCES:
            raise RuntimeError("J_r^T has no forward-difference product: assemble J first")
        wf, yf = self._work()
        xz = x.copy()
        xz.getArray()[bc] = 0.0
        red.T.mult(xz, wf)
        self.full().multTranspose(wf, yf)
        red.T.multTranspose(yf, y)
        ya = y.getArray()
        ya[bc] += x.getArray(readonly=True)[bc]
        del ya
        xz.destroy()

    def _work(self):
        if self._wf is None:
            self._wf, self._yf = self.full().createVecs()
        return self._wf, self._yf

    def _difference(self, v, y):
        t0 = time.perf_counter()
        vmax = v.norm(PETSc.NormType.INFINITY)
        if vmax == 0.0:
            y.set(0.0)
            return
        eps = STEP * max(1.0, self._base_x.norm(PETSc.NormType.INFINITY)) / vmax
        bc = self.problem.bc_idx
        self._base_x.copy(self._xp)
        self._xp.axpy(eps, v)
        xa = self._xp.getArray()
        xa[bc] = self._base_x.getArray(readonly=True)[bc]
        del xa
        self.problem.residual(self._xp, y)
        y.axpy(-1.0, self._base_F)
        y.scale(1.0 / eps)
        ya = y.getArray()
        ya[bc] = v.getArray(readonly=True)[bc]
        del ya
        self.stats.assembly_s += time.perf_counter() - t0
        self.stats.difference_residuals += 1

    def free(self) -> None:
        """Destroy the work vectors (not named ``destroy``: petsc4py calls a context's destroy itself)."""
        for v in (self._base_x, self._base_F, self._xp, self._wf, self._yf):
            if v is not None:
                v.destroy()
