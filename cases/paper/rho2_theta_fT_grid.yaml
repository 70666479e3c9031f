# fig:theta_fl_effect_rho_2: colour maps of f over theta x f_T at r = 2, L = 1000 d.
# Differs from the paper: idealised inlet (linear velocity, mean 5, well mixed) at every angle.
name: rho2_theta_fT
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nx: 250, numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [25.0, 29.0, 31.0]
  inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]
