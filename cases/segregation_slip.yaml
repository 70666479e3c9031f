# Basal slip at constant shear rate (fig:theta_fl_effect_rho_2_slip a): u = u_b + gd0 y,
# u_b = 5 % of the inlet free-surface velocity (2 x mean = 10), gd0 = the inlet's 0.4.
name: segregation_slip5_theta29
scene: segregation
chute: {theta_deg: 29.0, length: 1000.0}
material: {density_ratio: 2.0}
inlet:
  height: 25.0
  velocity: {profile: linear, mean: 5.0}
  concentration: {profile: uniform, value: 0.5}
flow: {kind: uniform_shear, shear_rate: 0.4, slip_fraction: 0.05}
numerics: {nx: 250, nxi: 25}
