# On the public-estimate model (docs/model.md) with the printed laws, the model and laws
# the suite shipped before the identified geometry became the default (docs/results.md).
# Sim 4 with automatic switching on det A: the supervisor enters mcc when the
# normalised det A measure falls below one threshold and leaves it above a second
# (hysteresis, minimum dwell), instead of the paper's manual t_in = 8 s, t_out = 15 s.
# Expected: as Sim 4, completes the 3.0 m path.
#
# One params file for every node of the run (as ros2 launch passes it to each):
#   jem_sim run params/scenarios/estimate/sim4_auto.yaml --out bags/estimate/sim4_auto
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
    law: mcc
    null_space: printed           # vsc (27) outside the mcc window, as printed: the restricted
                                  # forms fail from t = 0 here (docs/controller.md)
    path:
      length_m: 3.0
    gains:
      G_m: [10.0, 10.0]           # [1/s]
    switching:
      mode: auto
      # Switch on det A, normalised: the conditioning of H_Mm N_J (sigma_min/sigma_max, rows
      # scaled), which is zero exactly where det [J_m; H_Mm] is and carries no units
      # (docs/controller.md, docs/singularity-study.md). Thresholds from the study: the
      # measure stays above 1e-4 on Sim 2 and dips below 3e-5 near 10.5 s and 15 s of Sim 3.
      measure: vs_sigma_ratio
      enter_below: 3.0e-5         # [-] enter mcc below
      exit_above: 1.0e-4          # [-] leave mcc above
      min_dwell_s: 1.0            # [s] at least this long in each law
jem_recorder:
  ros__parameters:
    urdf_path: package://jem_description/urdf/jem_rms_sfa.urdf  # /robot_description: the plant's model
