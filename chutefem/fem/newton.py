"""Newton (PETSc SNES) on the reduced system  T^T R(T x) = 0,  J_r = T^T J T (PtAP).

Exact Jacobian (ufl.derivative), backtracking line search, MUMPS LU. Options
are set under a unique prefix so that solvers never share PETSc options.

Dirichlet conditions are imposed in the reduced space: x0 carries the values,
the residual rows are replaced by x - x_D and the Jacobian rows by identity
(MatZeroRows with KEEP_NONZERO_PATTERN so the PtAP result can be reused).
"""
from __future__ import annotations

import time

import dolfinx_solver  # noqa: F401
import numpy as np
import ufl
from petsc4py import PETSc

from dolfinx import fem
from dolfinx.fem import petsc as fpetsc


class ReducedNewton:
    def __init__(self, W, w, F_ufl, red, bc_idx, bc_val, jit_options=None,
                 prefix="chute_", snes_options=None, monitor=None):
        self.W, self.w, self.red = W, w, red
        dw = ufl.TrialFunction(W)
        t0 = time.perf_counter()
        self.F = fem.form(F_ufl, jit_options=jit_options)
        self.Jf = fem.form(ufl.derivative(F_ufl, w, dw), jit_options=jit_options)
        self.t_compile = time.perf_counter() - t0
        self.b = fpetsc.create_vector(W)                 # 0.11: takes a FunctionSpace
        self.A = fpetsc.create_matrix(self.Jf)
        self.Fr = red.create_reduced_vector()
        self.xr = red.create_reduced_vector()
        self.bc_idx = np.asarray(bc_idx, dtype=PETSc.IntType)
        self.bc_val = np.asarray(bc_val, dtype=PETSc.ScalarType)
        self.bc_glob = (self.bc_idx + red.rstart).astype(PETSc.IntType)
        self.monitor = monitor
        self.t_asm = 0.0
        self.t_ptap = 0.0
        self.n_F = 0
        self.n_J = 0
        opts = {"snes_type": "newtonls", "snes_linesearch_type": "bt",
                "snes_rtol": 1e-10, "snes_atol": 1e-9, "snes_stol": 0.0, "snes_max_it": 50,
                "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                "mat_mumps_icntl_14": 200}
        if snes_options:
            opts.update(snes_options)
        self.prefix = prefix
        o = PETSc.Options()
        # abandoned stages (e.g. a failed sequencing level) leave options unread: no exit warning
        o["options_left"] = 0
        for k, v in opts.items():
            o[prefix + k] = v
        self.snes = PETSc.SNES().create(W.mesh.comm)
        self.snes.setOptionsPrefix(prefix)
        self.snes.setFromOptions()
        self.snes.getKSP().setFromOptions()
        self.snes.getKSP().getPC().setFromOptions()
        self.snes.setFunction(self._F, self.Fr)
        self.history = []
        self.snes.setMonitor(self._monitor)

    def _monitor(self, snes, it, rnorm):
        self.history.append(rnorm)
        if self.monitor is not None and self.red.comm.rank == 0:
            self.monitor(it, rnorm)

    # -- callbacks --
    def _update(self, x):
        self.red.expand(x, self.w.x.petsc_vec)

    def _F(self, snes, x, Fr):
        t0 = time.perf_counter()
        self._update(x)
        with self.b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(self.b, self.F)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.red.restrict(self.b, Fr)
        xa = x.getArray(readonly=True)
        fa = Fr.getArray()
        fa[self.bc_idx] = xa[self.bc_idx] - self.bc_val
        del fa
        self.t_asm += time.perf_counter() - t0
        self.n_F += 1

    def _J(self, snes, x, Jr, P):
        t0 = time.perf_counter()
        self._update(x)
        self.A.zeroEntries()
        fpetsc.assemble_matrix(self.A, self.Jf)
        self.A.assemble()
        t1 = time.perf_counter()
        self.red.ptap(self.A)
        Jr.zeroRows(self.bc_glob, diag=1.0)
        self.t_asm += t1 - t0
        self.t_ptap += time.perf_counter() - t1
        self.n_J += 1

    def solve(self, xr0):
        """xr0: reduced initial guess (Dirichlet values are enforced in it)."""
        xr0.getArray()[self.bc_idx] = self.bc_val
        xr0.copy(self.xr)
        if self.red.Jr is None:
            self._update(self.xr)
            self.A.zeroEntries()
            fpetsc.assemble_matrix(self.A, self.Jf)
            self.A.assemble()
            self.red.ptap(self.A)
            self.snes.setJacobian(self._J, self.red.Jr, self.red.Jr)
        self.history = []
        t0 = time.perf_counter()
        self.snes.solve(None, self.xr)
        self.t_solve = time.perf_counter() - t0
        self._update(self.xr)
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        return its, reason
