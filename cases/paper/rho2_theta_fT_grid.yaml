# fig:theta_fl_effect_rho_2: colour maps of f over theta x f_T at r = 2, L = 1000 d.
# Differs from the paper: idealised inlet (linear velocity, mean 5, well mixed) at every angle.
name: rho2_theta_fT
base: ../default.yaml
method: fem
grid:
  chute.theta_deg: [25.0, 29.0, 31.0]
  inlet.concentration.value: [0.1, 0.3, 0.5, 0.7]
