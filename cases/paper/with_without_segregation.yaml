# fig:with_without_evolution_theta25 (b) and fig:with_without_evolution (b): f on the frozen
# fully developed flow carrying the inlet's mass flux (no intercoupling), r = 2, f_T = 0.5,
# at 25 and 31 deg, L = 1000 d.
# Differs from the paper: idealised inlet (linear velocity, mean 5, h0 = 25, well mixed).
name: with_without_segregation
base: ../segregation.yaml
method: fem
grid:
  chute.theta_deg: [25.0, 31.0]
