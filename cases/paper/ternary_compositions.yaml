# A ternary mixture (cases/ternary.yaml: glass, alumina, steel at 25 deg) over its inlet composition:
# from glass-rich to steel-rich, the intermediate alumina at a third. Not in the paper (a binary one):
# the multicomponent particle-force theory of Sahu, Kumawat, Agrawal & Tripathi (JFM 2023) in the
# spatially developing chute, two-way coupled (docs/model.md, "Mixtures of N species").
# On a chute of 5000 d. `chutefem sweep` solves the points by the FEM; benchmarks/mixture_crosscheck.py
# solves them by both solvers and tabulates their difference (docs/results/mixture_crosscheck.md).
name: ternary_compositions
base: ../ternary.yaml
method: fem
set: {chute.length: 5000.0}
grid:
  inlet.concentration.values:
    - {glass: 0.6, alumina: 0.2, steel: 0.2}
    - {glass: 0.4, alumina: 0.3, steel: 0.3}
    - {glass: 0.34, alumina: 0.33, steel: 0.33}
    - {glass: 0.2, alumina: 0.3, steel: 0.5}
    - {glass: 0.1, alumina: 0.3, steel: 0.6}
