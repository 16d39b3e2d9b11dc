# Parameters of the stand-in HIL target jem_hil_target; tables with types and ranges:
# docs/interfaces.md, or `jem_hil_target --help`; the protocol: docs/hil-protocol.md.
# The physics parameters are jem_plant's (same names, defaults and meaning).
# Run: jem_hil_target --ros-args --params-file params/hil_target.yaml
jem_hil_target:
  ros__parameters:
    # realtime: 1 kHz on absolute deadlines, zero-order hold of the latest valid command; stepped:
    # one step per command answering the latest state (deterministic, like the plant's lockstep)
    mode: "realtime"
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
    # IPv4 address the target binds its UDP socket to (loopback by default; 0.0.0.0 = every
    # interface)
    bind_address: "127.0.0.1"
    # UDP port of the target
    port: 47002
    # IPv4 address of the bridge; datagrams from any other sender are dropped
    bridge_address: "127.0.0.1"
    # UDP port of the bridge
    bridge_port: 47001
    # realtime: no valid command for this long [ms] -> safe state (zero torque, brakes on j4-j12)
    command_timeout_ms: 50.0
    # stepped: no valid command for this long [s] -> safe state (brakes on; the target keeps
    # offering its state)
    stepped_timeout_s: 10.0
    # stepped: offer the current state again (new sequence number) after this long [ms] without
    # its answer, so a lost datagram does not stall the run
    resend_ms: 20.0
