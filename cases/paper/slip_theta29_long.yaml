# fig:theta_fl_effect_rho_2_slip, long version for the f = 0.8 onset at 30 % slip, which lies
# beyond 10000 d with c = 3: the same scene as slip_theta29.yaml on L = 20000 d, solved with
# the marching cross-check (adaptive dx, 100 cells graded 30x towards the surface), because
# the FEM segregation scene does not converge on L = 20000 d (Newton stalls on the coarse
# sequencing level; no continuation is tried for this scene).
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed).
name: slip_theta29_long
base: ../segregation_slip.yaml
method: marching
grid:
  chute.length: [20000.0]
  numerics.nxi: [100]
  numerics.surface_grading: [30.0]
  flow.slip_fraction: [0.05, 0.30]
