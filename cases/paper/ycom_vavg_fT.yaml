# fig:ycom_vavg_theory (b, d): y_com,H, y_com,L and v_avg along x for f_T = 0.3, 0.5, 0.7 at
# r = 1.9, theta = 29 deg.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed), and
# L = 20000 d (nx = 800) because with c = 3 segregation develops ~10x more slowly (docs/model.md).
name: ycom_vavg_fT
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [29.0]
  chute.length: [20000.0]
  numerics.nx: [800]
  material.density_ratio: [1.9]
  inlet.concentration.value: [0.3, 0.5, 0.7]
