# CALIBRATION, NOT THE DEFAULT: material.c = 0.56 and material.a = 0 are the values that
# best reproduce the paper's quantitative statements at its idealised inlet (h0 = 25, linear
# velocity with mean 5, well mixed), found by postprocess/calibrate.py (table and misfit in
# runs/calibration/calibration.md). The package defaults stay c = 3 (Stokes), a = 0 (docs/model.md).
# Marching solver, cells graded 30x towards the surface, as in the calibration.
# fig:FDF_segregation (a) with the calibrated drag: L_seg vs density ratio at theta = 29 deg
# for f_T = 0.3, 0.5, 0.7 (statement S3: L_seg >> L_flow at low r; calibrated model,
# f_T = 0.5: L_seg / L_flow = 8.4 at r = 1.1).
name: fdf_rho_theta29_calibrated
base: ../../default.yaml
method: marching
grid:
  material.c: [0.56]
  material.a: [0.0]
  chute.theta_deg: [29.0]
  chute.length: [20000.0]
  numerics.nxi: [50]
  numerics.surface_grading: [30.0]
  material.density_ratio: [1.1, 1.5, 1.9, 2.3, 2.7]
  inlet.concentration.value: [0.3, 0.5, 0.7]
