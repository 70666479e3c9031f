# fig:with_without_evolution_theta25 (a) and fig:with_without_evolution (a): the coupled model
# (evolving flow, intercoupling) for r = 2, f_T = 0.5 at 25 and 31 deg, L = 1000 d.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed).
name: with_without_coupled
base: ../default.yaml
method: fem
grid:
  chute.theta_deg: [25.0, 31.0]
