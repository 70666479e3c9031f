# A ternary mixture (docs/model.md, "Mixtures of N species"): glass, alumina and steel beads of one
# size at 25 deg on the default chute, coupled both ways with the rheology. Every other value is the
# default case's (cases/default.yaml); the lightest species (glass) is the reference, its fraction
# the remainder.
name: ternary_theta25
scene: coupled
chute:    {theta_deg: 25.0, length: 1000.0}
material:
  species:
    - {name: glass, density: 1.0}
    - {name: alumina, density: 1.6}
    - {name: steel, density: 3.1}
inlet:
  height: 25.0
  velocity:      {profile: linear, mean: 5.0}
  concentration: {profile: uniform, values: {glass: 0.4, alumina: 0.3, steel: 0.3}}
