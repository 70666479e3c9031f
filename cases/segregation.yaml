# Segregation without intercoupling (panels b of fig:with_without_evolution):
# f on the frozen fully developed flow that carries the inlet's mass flux.
name: segregation_fd_theta25
scene: segregation
chute: {theta_deg: 25.0, length: 1000.0}
material: {density_ratio: 2.0}
inlet:
  height: 25.0
  velocity: {profile: linear, mean: 5.0}
  concentration: {profile: uniform, value: 0.5}
flow: {kind: fully_developed}
numerics: {nx: 250, nxi: 25}
