# fig:FDF_segregation (b), the 31 deg points: as fdf_theta_rho2.yaml (r = 2, f_T = 0.3, 0.5,
# 0.7, L = 40000 d chosen to saturate Delta y_com, nx = 400) with newton_max_it = 100: at
# 31 deg the r = 1 stage on the coarse 200 x 13 level needs more than the default 30 Newton
# iterations from the default initial state.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed).
name: fdf_theta31_rho2
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.length: [40000.0]
  numerics.nx: [400]
  numerics.newton_max_it: [100]
  material.density_ratio: [2.0]
  chute.theta_deg: [31.0]
  inlet.concentration.value: [0.3, 0.5, 0.7]
