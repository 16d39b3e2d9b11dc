# A small real sweep (make sweep-demo): Sim 2 shortened to 6 s, a 2 x 4 grid of the
# controller's mass error and the arm's K_M, to see the table and the figures quickly.
#   jem_sweep run params/sweeps/demo.yaml --out bags/sweep_demo
#   jem_sweep report bags/sweep_demo
name: demo
scenario: ../scenarios/sim2.yaml
seed: 13
samples: 1
end_time: 6.0
vary:
  controller_model.mass: {values: [0.0, 0.2]}
  plant.stiffness: {values: [-0.5, -0.2, 0.2, 0.5], relative: true}
