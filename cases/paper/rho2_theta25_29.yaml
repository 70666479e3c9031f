# fig:rho_2_theta_25 (f and u profiles at several x, 25 deg), fig:colormaps_25 (b) (f colour
# map, 25 deg) and fig:rho_2_theta_25_ycom (y_com,H and y_com,L along x at 25 and 29 deg):
# the default case (r = 2, f_T = 0.5, L = 1000 d) on 250 x 25 uniform cells at the two angles.
# Differs from the paper: the DEM-fitted inlet profiles (f ~ 0.51) are not published; the
# paper's idealised inlet is used (linear velocity with mean 5, h0 = 25, well mixed f = 0.5).
name: rho2_theta25_29
base: ../default.yaml
method: fem
# the cells these figures were published on (the coupled scene's defaults before 2026-12-17)
set: {numerics.nx: 250, numerics.nxi: 25, numerics.surface_grading: 1.0, numerics.inlet_grading: 1.0}
grid:
  chute.theta_deg: [25.0, 29.0]
