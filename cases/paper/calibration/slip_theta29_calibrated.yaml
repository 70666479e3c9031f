# CALIBRATION, NOT THE DEFAULT: material.c = 0.56 and material.a = 0 are the values that
# best reproduce the paper's quantitative statements at its idealised inlet (h0 = 25, linear
# velocity with mean 5, well mixed), found by postprocess/calibrate.py (table and misfit in
# runs/calibration/calibration.md). The package defaults stay c = 3 (Stokes), a = 0 (docs/model.md).
# Marching solver, cells graded 30x towards the surface, as in the calibration.
# fig:theta_fl_effect_rho_2_slip with the calibrated drag: segregation on the prescribed
# uniform-shear flow (shear rate 0.4, h = 25, theta = 29 deg, r = 2, f_T = 0.5), basal slip 5 %
# and 30 % of the inlet free-surface velocity (statement S2: f = 0.8 first near 250 d and 500 d;
# calibrated model: 124 d and 517 d). 400 cells across: the f = 0.8 onset sits in the
# sub-surface segregation shock and converges slowly with the cell count.
name: slip_theta29_calibrated
base: ../../segregation_slip.yaml
method: marching
grid:
  material.c: [0.56]
  material.a: [0.0]
  chute.length: [2000.0]
  numerics.nxi: [400]
  numerics.surface_grading: [30.0]
  flow.slip_fraction: [0.05, 0.30]
