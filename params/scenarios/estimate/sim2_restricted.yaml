# On the public-estimate model (docs/model.md), as params/scenarios/sim2_restricted.yaml.
# Sim 2 of the paper (section 5.1) with the constraint-exact vsc: the null-space term
# N_J (H_Mm N_J)^+ (task priority), which meets the end-effector constraint and the
# vibration-suppression constraint (22) exactly and is singular where det A = 0.
# Expected: diverges within the first 0.1 s (H_Mm N_J has one
# structurally tiny singular value, the j6/j7 counter-rotation; docs/controller.md).
# Another form: null_space restricted_printed (the printed right-hand side of (27)).
#
#   jem_sim run params/scenarios/estimate/sim2_restricted.yaml --offline --out bags/estimate/sim2_restricted
jem_plant:
  ros__parameters:
    mode: lockstep                # deterministic: each state waits for its effort
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf
    dt: 0.001                     # [s] sampling time of section 5.1
    end_time: 40.0                # [s] total time of the simulation
    lockstep_min_subscribers: 2   # the controller and the recorder, so nothing is lost
    lockstep_min_clock_subscribers: 1  # the recorder's /clock reader, matched before state 0
    # No actuator saturation (as in sim2.yaml): the controller's divergence check ends a run.
    torque_limit: [10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0]
jem_controller:
  ros__parameters:
    wait_for_subscribers: 1       # the recorder: it records from the first state on
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf
    law: vsc
    null_space: restricted        # printed | restricted | restricted_printed
    path:
      length_m: 1.0
jem_recorder:
  ros__parameters:
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf  # /robot_description: the plant's model
