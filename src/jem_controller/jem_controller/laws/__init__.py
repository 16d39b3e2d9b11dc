"""The paper's control laws, one module each, behind the common :class:`Law` interface.

- :mod:`.rmc`: reactionless motion control, eqs. (23)-(25)
- :mod:`.vsc`: vibration suppression control, eqs. (26)-(28)
- :mod:`.mcc`: momentum conservation control, eqs. (18)-(20)
"""

from jem_controller.laws.base import Law, LawInput, ee_reference_acceleration
from jem_controller.laws.mcc import MomentumConservationControl
from jem_controller.laws.rmc import ReactionlessMotionControl
from jem_controller.laws.vsc import VibrationSuppressionControl

__all__ = [
    "Law",
    "LawInput",
    "MomentumConservationControl",
    "ReactionlessMotionControl",
    "VibrationSuppressionControl",
    "ee_reference_acceleration",
]
