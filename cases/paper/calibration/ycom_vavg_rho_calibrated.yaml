# CALIBRATION, NOT THE DEFAULT: material.c = 0.56 and material.a = 0 are the values that
# best reproduce the paper's quantitative statements at its idealised inlet (h0 = 25, linear
# velocity with mean 5, well mixed), found by postprocess/calibrate.py (table and misfit in
# runs/calibration/calibration.md). The package defaults stay c = 3 (Stokes), a = 0 (docs/model.md).
# Marching solver, cells graded 30x towards the surface, as in the calibration.
# fig:ycom_vavg_theory (a, c) with the calibrated drag: y_com,H, y_com,L, v_avg along x for
# r = 1.1, 1.5, 2.7, f_T = 0.5, theta = 29 deg (statement S1: Delta y_com saturates near
# 2000 d for r = 1.5 and 1000 d for r = 2.7; calibrated model: 3864 d and 1682 d).
name: ycom_vavg_rho_calibrated
base: ../../default.yaml
method: marching
grid:
  material.c: [0.56]
  material.a: [0.0]
  chute.theta_deg: [29.0]
  chute.length: [20000.0]
  numerics.nxi: [50]
  numerics.surface_grading: [30.0]
  material.density_ratio: [1.1, 1.5, 2.7]
  inlet.concentration.value: [0.5]
