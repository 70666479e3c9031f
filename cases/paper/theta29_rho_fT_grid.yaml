# fig:theta_29_rho_fl_effect: colour maps of f over r x f_T at theta = 29 deg, L = 1000 d.
# Differs from the paper: the paper's DEM-fitted inlet velocity is not published; the
# paper's own idealised inlet is used (linear velocity with mean 5, h0 = 25, well mixed).
name: theta29_rho_fT
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nx: 250, numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [29.0]
  material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
  inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]
