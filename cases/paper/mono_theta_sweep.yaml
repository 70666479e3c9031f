# fig:long_chute_h_25d_v0_5 (v_avg, h, L_flow vs theta) and fig:rho_1.0_theta_25 (the 29 deg
# point: velocity profiles at several x and v_avg(x)): monodisperse development, h0 = 25,
# linear inlet with mean 5, theta = 26..32 deg. L = 10000 d so that L_flow is reached.
# theta = 25 deg is added for the L_flow stars of fig:FDF_segregation (b). newton_max_it = 100:
# from the default initial state, 31 and 32 deg need 38+ Newton iterations on the coarse level.
# Differs from the paper: fig:rho_1.0_theta_25 used the DEM-fitted inlet at 29 deg (not
# published); the paper's idealised linear inlet (mean 5) is used instead.
name: mono_theta
base: ../flow.yaml
method: fem
grid:
  chute.length: [10000.0]
  numerics.nx: [500]
  numerics.newton_max_it: [100]
  chute.theta_deg: [25.0, 26.0, 27.0, 28.0, 29.0, 30.0, 31.0, 32.0]
