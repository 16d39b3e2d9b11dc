# Sim 2 of the paper (section 5.1) with the constraint-exact vsc: the null-space term
# N_J (H_Mm N_J)^+ (task priority), which meets the end-effector constraint and the
# vibration-suppression constraint (22) exactly and is singular where det A = 0.
# Expected with the default model: diverges at 9.23 s, 20 ms after det A changes sign, as
# Sim 1's rmc does: with the task-priority right-hand side, rmc and vsc are one law wherever
# det A != 0 (docs/identification.md, section 2). Sim 2 itself runs restricted_printed (the
# printed right-hand side of (27)) and completes. On the public estimate this form diverges
# within 0.1 s (H_Mm N_J has one structurally tiny singular value; docs/controller.md).
#
#   jem_sim run params/scenarios/sim2_restricted.yaml --offline --out bags/sim2_restricted
jem_plant:
  ros__parameters:
    mode: lockstep                # deterministic: each state waits for its effort
    dt: 0.001                     # [s] sampling time of section 5.1
    end_time: 40.0                # [s] total time of the simulation
    lockstep_min_subscribers: 2   # the controller and the recorder, so nothing is lost
    lockstep_min_clock_subscribers: 1  # the recorder's /clock reader, matched before state 0
    # No actuator saturation (as in sim2.yaml): the controller's divergence check ends a run.
    torque_limit: [10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0]
jem_controller:
  ros__parameters:
    wait_for_subscribers: 1       # the recorder: it records from the first state on
    law: vsc
    null_space: restricted        # printed | restricted | restricted_printed
    path:
      length_m: 1.0
jem_recorder:
  ros__parameters: {}
