"""The JEM-RMS/SFA robot description: the URDFs (:mod:`.files`) and :mod:`.model`, the loader.

Two models ship in ``urdf/``: the default, the geometry identified from the paper's
section 5 outcomes (``jem_rms_sfa_identified.urdf``), and the public estimate
(``jem_rms_sfa.urdf``), which :mod:`.geometry` parametrises.

Shared by the plant (which integrates the model), the controller (which inverts it) and
the tools that draw it; docs/model.md gives the basis of every number in the URDF.
"""
