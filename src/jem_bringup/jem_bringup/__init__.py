"""Bringup of the JEM-RMS/SFA suite: what puts the plant, the controller and the recorder together.

- :mod:`.runner`: a scenario as a ROS graph of node processes, in one process offline, or with
  the HIL target and bridge in the plant's place; the summary of a run.
- :mod:`.sim_cli`: ``jem_sim``, the command behind ``make run``.
- :mod:`.sweep`: ``jem_sweep``, many offline runs of a scenario on Dask distributed.
- ``launch/jem_sim.launch.py``: the same graph with ``ros2 launch`` on a full ROS 2 install.

The only package that imports both the plant (``jem_dynamics_sim``) and the controller
(``jem_controller``); neither of those imports the other.
"""
