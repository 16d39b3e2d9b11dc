# jem_hil_bridge: parameters come with the hardware-in-the-loop issue (`jem_hil_bridge --help`).
jem_hil_bridge:
  ros__parameters: {}
