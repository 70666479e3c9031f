# fig:with_without_evolution_theta25 (a) and fig:with_without_evolution (a): the coupled model
# (evolving flow, intercoupling) for r = 2, f_T = 0.5 at 25 and 31 deg, L = 1000 d.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed).
name: with_without_coupled
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nx: 250, numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [25.0, 31.0]
