# jem_hil_target: parameters come with the hardware-in-the-loop issue (`jem_hil_target --help`).
jem_hil_target:
  ros__parameters: {}
