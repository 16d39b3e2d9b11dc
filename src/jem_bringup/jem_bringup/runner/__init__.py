"""Scenario runner behind ``jem_sim``: the ROS graph, the one-process offline loop, the summary.

- :mod:`.scenario` loads and checks a scenario params file.
- :mod:`.graph` starts plant, controller and recorder as separate processes (as
  ``ros2 launch`` would) and stops them cleanly.
- :mod:`.hil` puts ``jem_hil_target`` and ``jem_hil_bridge`` in the plant's place
  (``--plant hil``), seeded from the scenario's ``jem_plant`` section.
- :mod:`.offline` runs the same plant and controller code in one process and
  writes the same bag.
- :mod:`.summary` computes ``summary.json`` from a bag, so both paths share it.
"""
