# fig:long_chute_h_25d_v0_5 and L_flow vs theta: monodisperse development, h0 = 25,
# linear inlet with mean 5, theta = 26..32 deg. L = 10000 d so that L_flow is reached.
name: mono_theta
base: ../flow.yaml
method: fem
grid:
  chute.length: [10000.0]
  numerics.nx: [500]
  chute.theta_deg: [26.0, 27.0, 28.0, 29.0, 30.0, 31.0, 32.0]
