# Monodisperse development at 29 deg (fig:long_chute_h_25d_v0_5): h0 = 25,
# linear inlet with mean 5. No f field is built.
name: flow_theta29
scene: flow
chute: {theta_deg: 29.0, length: 1000.0}
inlet:
  height: 25.0
  velocity: {profile: linear, mean: 5.0}
numerics: {nx: 250, nxi: 25}
