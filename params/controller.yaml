# Node jem_controller: path tracking with vibration suppression (paper sections 2-4).
# Defaults of section 5.1; `jem_controller --help` lists every parameter with its range.
# Nested maps are parameter name prefixes: gains.K_p, path.length_m, ...
jem_controller:
  ros__parameters:
    law: vsc                      # rmc (25) | vsc (28) | mcc = vsc with mcc (18) switching
    backend: compiled             # compiled (C++ step) | reference (the Python modules, ~10x slower)
    null_space: restricted_printed  # restricted_printed | restricted (task priority) | printed (24)/(27)
    gains:
      K_p: [1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]   # [1/s^2] position (m), orientation (rad)
      K_d: [10.0, 10.0, 10.0, 20.0, 20.0, 20.0]         # [1/s]
      G_M: [5000.0, 5000.0, 5000.0]                     # [1/s] vibration suppression
      G_m: [10.0, 10.0]                                 # [1/s] momentum feedback (mcc)
      D_m: [10.0, 10.0, 10.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0]       # [N m s/rad] plant damping model
      D_mc: [1.0, 1.0, 1000.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]      # [N m s/rad] control damping
      D_mc_sign: damping          # damping (-D_mc qd) | printed (+D_mc qd, as eqs. 18/25/28 print)
    path:
      direction: [0.0, 0.0, 1.0]  # base frame, normalised
      length_m: 1.0               # [m]
      duration_s: 20.0            # [s] fifth-order time scaling
      start_s: 0.0                # [s] after the first state
    switching:
      mode: none                  # none | manual (t_in, t_out) | auto (measure + hysteresis)
      t_in: 8.0                   # [s] manual
      t_out: 15.0                 # [s] manual
      measure: vs_sigma_ratio     # auto: normalised det A measure (docs/controller.md)
      enter_below: 1.0e-3         # [-] auto: enter mcc below
      exit_above: 3.0e-3          # [-] auto: leave mcc above
      min_dwell_s: 1.0            # [s] auto: minimum time between switches
    divergence:
      tau_limit: 100.0            # [N m] smallest URDF effort limit
      ee_pos_error_limit_m: 0.05  # [m]
      ee_ori_error_limit_rad: 0.2 # [rad]
    urdf_path: ""                 # file or package:// URI; empty: the default (identified) model
    use_motor_states: true        # pair each joint state with the motor state of its stamp
    state_timeout_ms: 500.0       # [ms] wall time without a state -> stop commanding (WARN)
    wait_for_subscribers: 0       # hold the first state until each output has N subscribers
    answer_states: latest         # latest: skip superseded states (realtime) | every (replay)
    pose_rate_hz: 100.0           # [Hz] ee_pose, ee_pose_desired, momentum; 0: every answer
    realtime_priority: 0          # SCHED_FIFO 1..99 (CAP_SYS_NICE or ulimit -r); 0: normal
    cpu_affinity: [-1]            # CPU ids of the control thread, e.g. [1]; [-1]: no change
