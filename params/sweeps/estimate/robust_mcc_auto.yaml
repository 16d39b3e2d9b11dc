# Robustness study (docs/robustness.md): mcc switched on det A (sim4_auto), 3.0 m,
# under controller-model errors, on the public estimate (params/scenarios/estimate).
# Each sample draws one size per error, uniform over the range, and gives every link
# (joint) an independent random sign:
#   controller_model.mass, .inertia: the controller's own link masses and inertias (about
#     the CoM) are m (1 +- e), I (1 +- e), e in [0, 0.2]; the arm keeps the nominal ones;
#   plant.stiffness: the arm's K_M of j1-j3 is K_M (1 +- e), e in [0, 0.5]; the laws do
#     not model K_M (docs/controller.md), so this is an error of the model they assume.
#   jem_sweep run params/sweeps/estimate/robust_mcc_auto.yaml --out bags/robustness_estimate/mcc_auto
name: robust_mcc_auto
scenario: ../../scenarios/estimate/sim4_auto.yaml
seed: 1303
samples: 200
vary:
  controller_model.mass: {uniform: [0.0, 0.2], sign: random}
  controller_model.inertia: {uniform: [0.0, 0.2], sign: random}
  plant.stiffness: {uniform: [0.0, 0.5], sign: random, relative: true}
