# The default case with the mass-consistent transport of docs/model.md ("Transport: paper and
# conservative"): v_y from continuity, the species equation in conservative form, h from the volume
# flux. Every column then carries the inlet volume, heavy and mass fluxes (summary.json:
# volume_flux_error, species_flux_drift, flux_error at solver tolerance) and the far field is the
# fully developed state of the inlet fluxes. Compare with cases/default.yaml (the paper's model):
#   chutefem run cases/conservative.yaml            (FEM; --method marching for the cross-check)
name: rho2_theta25_conservative
scene: coupled
model: {transport: conservative}
