# fig:theta_fl_effect_rho_2_slip: segregation on a prescribed uniform-shear flow (gd0 = the
# inlet's 0.4, h = 25) with basal slip u_b = 5 % and 30 % of the inlet free-surface velocity,
# theta = 29 deg, r = 2, f_T = 0.5.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed); the
# chute is 10000 d (not 1000 d) because with c = 3 the f = 0.8 contour forms ~10x further
# downstream than in the paper; nx = 1000 keeps dx = 10 d.
name: slip_theta29
base: ../segregation_slip.yaml
method: fem
grid:
  chute.length: [10000.0]
  numerics.nx: [1000]
  numerics.newton_max_it: [60]
  flow.slip_fraction: [0.05, 0.30]
