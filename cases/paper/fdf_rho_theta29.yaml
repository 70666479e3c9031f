# fig:FDF_segregation (a): L_seg vs density ratio at theta = 29 deg for f_T = 0.3, 0.5, 0.7.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed); the
# chute length 40000 d is chosen to saturate Delta y_com (L_seg ~ 9000-25000 d with c = 3),
# with coarse x cells (nx = 400, dx = 100 d; L_seg(r = 2) = 11536 d vs the marching 11784 d).
name: fdf_rho_theta29
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [29.0]
  chute.length: [40000.0]
  numerics.nx: [400]
  material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
  inlet.concentration.value: [0.3, 0.5, 0.7]
