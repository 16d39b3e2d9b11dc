# On the public-estimate model (docs/model.md) with the printed laws, the model and laws
# the suite shipped before the identified geometry became the default (docs/results.md).
# Sim 1 of the paper (section 5.1): reactionless motion control (25), 1.0 m along +z.
# Expected: destabilises at an algorithmic singularity of rmc (paper: about 10 s).
#
# One params file for every node of the run (as ros2 launch passes it to each):
#   jem_sim run params/scenarios/estimate/sim1.yaml --out bags/estimate/sim1
# Path +z (inertial), fifth-order time scaling over 20 s, 40 s run, 1 ms; other
# gains: the section 5.1 defaults of params/controller.yaml.
jem_plant:
  ros__parameters:
    mode: lockstep                # deterministic: each state waits for its effort
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf
    dt: 0.001                     # [s] sampling time of section 5.1
    end_time: 40.0                # [s] total time of the simulation
    lockstep_min_subscribers: 2   # the controller and the recorder, so nothing is lost
    lockstep_min_clock_subscribers: 1  # the recorder's /clock reader, matched before state 0
    # The paper's simulations have no actuator saturation: the bound is far above the
    # controller's divergence limit (tau_limit 100 N m): a divergence, not the plant, ends a run.
    torque_limit: [10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0]
jem_controller:
  ros__parameters:
    wait_for_subscribers: 1       # the recorder: it records from the first state on
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf
    law: rmc
    null_space: printed           # rmc (24) as printed: the restricted forms fail from t = 0 (docs/controller.md)
    path:
      length_m: 1.0
jem_recorder:
  ros__parameters:
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf  # /robot_description: the plant's model
