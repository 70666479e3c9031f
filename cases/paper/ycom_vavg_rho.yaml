# fig:ycom_vavg_theory (a, c): y_com,H, y_com,L and v_avg along x for r = 1.1, 1.5, 2.7 at
# f_T = 0.5, theta = 29 deg.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed), and
# L = 20000 d (nx = 800, dx = 25 d) instead of the paper's few thousand d, because with c = 3
# y_com saturates about ten times further downstream (docs/model.md).
name: ycom_vavg_rho
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [29.0]
  chute.length: [20000.0]
  numerics.nx: [800]
  material.density_ratio: [1.1, 1.5, 2.7]
  inlet.concentration.value: [0.5]
