# A coupled case with tabulated inlet profiles (as one would use DEM data):
# PCHIP interpolant through the points, paths relative to this file.
name: rho2_theta29_table
scene: coupled
chute: {theta_deg: 29.0, length: 500.0}
material: {density_ratio: 2.0}
inlet:
  height: 25.0
  velocity:      {profile: table, file: tables/inlet_velocity.csv}
  concentration: {profile: table, file: tables/inlet_concentration.csv}
numerics: {nx: 125, nxi: 25}
