"""The JEM-RMS/SFA robot description: ``urdf/jem_rms_sfa.urdf`` and :mod:`.model`, its loader.

Shared by the plant (which integrates the model), the controller (which inverts it) and
the tools that draw it; docs/model.md gives the basis of every number in the URDF.
"""
