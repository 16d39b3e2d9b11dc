# Parameters of the plant node jem_plant; tables with types and ranges: docs/interfaces.md,
# or `jem_plant --help`. Run: jem_plant --ros-args --params-file params/plant.yaml
jem_plant:
  ros__parameters:
    # lockstep: wait for the effort answering each state, sim time on /clock (deterministic);
    # realtime: 1 kHz wall-clock loop, zero-order hold of the latest effort
    mode: "lockstep"
    # implementation of the step: compiled (C++, jem_core) or reference (the Python
    # integrator the docs describe; same results to round-off)
    backend: "compiled"
    # step (sample) period [s]
    dt: 0.001
    # RK4 sub-steps per step
    substeps: 1
    # sim time [s] after which the plant stops with exit 0 (0 = run until stopped)
    end_time: 0.0
    # initial output-side joint angles j1..j12 [deg]; the motor side of j1-j3 is held here
    q0_deg: [-10.0, 40.0, -110.0, 20.0, 0.0, 0.0, 0.0, 50.0, -50.0, 0.0, 0.0, 45.0]
    # joint stiffness K_M of j1-j3 [N m/rad]
    stiffness: [8000.0, 8000.0, 8000.0]
    # joint damping D_M of j1-j3 [N m s/rad]
    damping_macro: [10.0, 10.0, 10.0]
    # joint damping D_m of j4-j12 [N m s/rad]
    damping_mini: [10.0, 10.0, 10.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0]
    # model file (URDF); empty = the one shipped with jem_description
    urdf_path: ""
    # |effort| bound of j4-j12 [N m]; efforts beyond it are rejected; an entry 0 takes that
    # joint's effort limit from the URDF
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # output-side encoder resolution [rad] (0 = exact)
    output_resolution_rad: 0.0
    # motor-side resolver resolution [rad] (0 = exact)
    motor_resolution_rad: 0.0
    # output-side encoder noise, standard deviation [rad] (0 = none)
    output_noise_rad: 0.0
    # motor-side resolver noise, standard deviation [rad] (0 = none)
    motor_noise_rad: 0.0
    # seed of the sensor noise generator
    sensor_seed: 0
    # history depth of the state, command and clock topics (reliable)
    qos_depth: 1000
    # realtime: no valid effort for this long [ms] -> safe state (zero torque, brakes on j4-j12)
    effort_timeout_ms: 50.0
    # lockstep: matched subscribers of joint_states required before the first state
    lockstep_min_subscribers: 1
    # lockstep: matched /clock subscribers required before the first state (1 with a recorder)
    lockstep_min_clock_subscribers: 0
    # realtime: matched subscribers of both state topics before the first cycle (0: at once)
    realtime_min_subscribers: 0
    # lockstep: wall time [s] to wait for the effort answering a state before exit 1
    lockstep_timeout_s: 10.0
    # period of the /diagnostics status (wall clock) [s]
    diagnostics_period_s: 1.0
    # minimum interval between two logs of the same kind of rejected effort [s]
    log_throttle_s: 1.0
    # SCHED_FIFO priority 1..99 of the loop thread (CAP_SYS_NICE or ulimit -r); 0: normal
    realtime_priority: 0
    # CPU ids the loop thread may run on, e.g. [1]; [-1]: no change
    cpu_affinity: [-1]
