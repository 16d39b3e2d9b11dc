# Parameters of the HIL bridge jem_hil_bridge; tables with types and ranges: docs/interfaces.md,
# or `jem_hil_bridge --help`; the protocol: docs/hil-protocol.md.
# Run: jem_hil_bridge --ros-args --params-file params/hil_bridge.yaml
jem_hil_bridge:
  ros__parameters:
    # IPv4 address the bridge binds its UDP socket to (loopback by default; 0.0.0.0 = every
    # interface)
    bind_address: "127.0.0.1"
    # UDP port of the bridge
    port: 47001
    # IPv4 address of the target; datagrams from any other sender are dropped
    target_address: "127.0.0.1"
    # UDP port of the target
    target_port: 47002
    # no valid state for this long [ms] -> the target is reported lost (ERROR diagnostics) and no
    # command is sent until states resume
    state_timeout_ms: 200.0
    # target time [s] after which the bridge exits 0, once the state at that time is answered (0 =
    # run until stopped or until the target's last state)
    end_time: 0.0
    # wall time [s] to wait for the controller's answer to the last state before exit 0
    end_grace_s: 2.0
    # publish /clock from the target time (sim time for the rest of the graph)
    publish_clock: false
    # joint_states subscribers (and one effort_command publisher) that must be matched before the
    # first state is published; states before that are dropped (counted)
    min_subscribers: 1
    # |effort| bound of j4-j12 [N m], as jem_plant: efforts beyond it are rejected; an entry 0
    # takes that joint's effort limit from the URDF
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # model file (URDF); empty = the one shipped with jem_description
    urdf_path: ""
    # history depth of the state, command and clock topics (reliable)
    qos_depth: 1000
    # period of the /diagnostics status (wall clock) [s]
    diagnostics_period_s: 1.0
    # minimum interval between two logs of the same kind of rejected effort [s]
    log_throttle_s: 1.0
