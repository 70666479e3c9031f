# fig:FDF_segregation (b): L_seg vs inclination at r = 2 for f_T = 0.3, 0.5, 0.7 (the L_flow
# stars come from mono_theta_sweep.yaml).
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed) at
# every angle; L = 40000 d chosen to saturate Delta y_com, nx = 400 (dx = 100 d).
# theta = 31 deg is in fdf_theta31_rho2.yaml (it needs more Newton iterations).
name: fdf_theta_rho2
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.length: [40000.0]
  numerics.nx: [400]
  material.density_ratio: [2.0]
  chute.theta_deg: [25.0, 27.0, 29.0]
  inlet.concentration.value: [0.3, 0.5, 0.7]
