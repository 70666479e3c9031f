# The default case: the paper's binary r = 2 mixture at 25 deg (fig:rho_2_theta_25,
# with the paper's idealised inlet: linear velocity with mean 5, well mixed f = 0.5).
# Every value below is the built-in default (tests/test_config.py checks it).
name: rho2_theta25
scene: coupled            # flow | segregation | coupled
chute:    {theta_deg: 25.0, length: 1000.0}
material: {density_ratio: 2.0, solids_fraction: 0.58, mu_s: 0.36713592501698417,
           mu_m: 0.7714948144126792, I0: 0.434, a: 0.0, b: 0.041, c: 3.0}
inlet:
  height: 25.0
  velocity:      {profile: linear, mean: 5.0}    # linear | bagnold | table (file: CSV y,u)
  concentration: {profile: uniform, value: 0.5}  # uniform | table (file: CSV y,f)
base:     {slip_velocity: 0.0}
model:    {transport: paper}  # paper | conservative (cases/conservative.yaml)
numerics: {nx: 125, nxi: 50, degree: 1, supg: false, species_scheme: auto, surface_closure: trace,
           surface_grading: 10.0, inlet_grading: 10.0,
           newton_rtol: 1.0e-10, newton_max_it: 50, shear_rate_floor: 1.0e-6,
           rtol: 1.0e-6, petsc_options: {}}
