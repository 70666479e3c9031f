"""The full-space Jacobian J as a PETSc matrix, assembled from its compiled form.

``fast`` (a large system on one rank): J is assembled by dolfinx into its own CSR matrix (scalar
rows: node-major, the component within the node, the PETSc layout of a blocked space) whose
arrays a PETSc AIJ matrix shares without a copy; else into a PETSc matrix through its
local-to-global map. Why: dolfinx's insertion is about twice as fast as PETSc's blocked
insertion (docs/design-notes.md, "Large systems"), but its CSR matrix has no distributed PETSc counterpart without a
copy, and it holds three MPI communicators for as long as it lives: MPICH has 2048, and a
process that keeps ~700 problems unreleased (the test suite did) runs out of them, after which
MUMPS fails to start. A large system's solver frees its J after each reduction (newton.py,
lean), so only there is the fast path taken.
"""

from __future__ import annotations

import dolfinx_solver  # noqa: F401  (before petsc4py)
import numpy as np
from dolfinx import fem, la
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc


class FullJacobian:
    def __init__(self, form, comm, fast: bool = False):
        """``form``: the compiled Jacobian form."""
        self.form = form
        self.serial = fast and comm.size == 1
        if self.serial:
            self._csr = fem.create_matrix(form, la.BlockMode.expanded)
            self._indptr = np.asarray(self._csr.indptr, dtype=PETSc.IntType)
            n = self._indptr.size - 1  # one rank: no ghost rows
            self.mat = PETSc.Mat().createAIJWithArrays((n, n), (self._indptr, self._csr.indices, self._csr.data),
                                                       comm=PETSc.COMM_SELF)
            # the values live in the dolfinx matrix (its array views do not keep it alive): tie it to
            # the PETSc object itself, which products (J T) may keep alive beyond this wrapper
            self.mat.setAttr("dolfinx_csr", self._csr)
        else:
            self._csr = None
            self.mat = fpetsc.create_matrix(form)

    def assemble(self) -> None:
        """J at the state the forms' coefficients hold now."""
        if self.serial:
            self._csr.data[:] = 0.0
            fem.assemble_matrix(self._csr, self.form)
            self.mat.stateIncrease()  # PETSc reads the shared values: tell it they changed
            return
        self.mat.zeroEntries()
        fpetsc.assemble_matrix(self.mat, self.form)
        self.mat.assemble()

    def destroy(self) -> None:
        self.mat.destroy()
        self._csr = self._indptr = None
