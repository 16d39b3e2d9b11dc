"""Joint brakes on the actuated joints: the plant's safe state (no ROS).

When the plant node loses its command stream it does what the real arm
would: zero motor torque on joints 4-12 and the joint brakes on. A braked
joint does not move, so the arm becomes the macro arm (joints 1-3, still
flexible, still damped) carrying a rigid mini arm locked at its current
angles. That is integrated exactly as the full plant, on the reduced model
of :func:`jem_description.model.lock_mini_arm` (whose joint-space inertia is
the block H_M(q) of M(q), paper eq. 17, at the locked configuration).

Engaging the brakes is an impulsive constraint qd_m -> 0. The brake impulse
acts on the actuated joints only, so the generalised momentum of the passive
joints is conserved through it (rows 1-3 of M qd)::

    H_M qd_M+ = H_M qd_M- + H_Mm qd_m-     =>     qd_M+ = qd_M- + H_M^-1 H_Mm qd_m-

The kinetic energy lost in the lock is what the brake pads absorb. Releasing
is continuous (qd_m = 0 on both sides).

The torque the brakes carry is what an actuated joint's torque sensor reads
while braked: with qd_m = qdd_m = 0, rows 4-12 of eq. (17) give::

    tau_brake = H_mM(q) qdd_M + c_m(q, qd) + D_m * 0
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from jem_description.model import N_PASSIVE, lock_mini_arm

from .dynamics import FlexibleJointPlant, PlantParams


class BrakedArm:
    """A :class:`FlexibleJointPlant` whose actuated joints can be braked.

    Offers what :class:`jem_dynamics_sim.sensors.Sensors` reads from a plant
    (``q``, ``v``, ``q_motor_macro``, ``joint_torques``), so the node measures
    either state the same way. Time is counted by the caller.
    """

    def __init__(
        self,
        model: pin.Model,
        params: PlantParams,
        q0: np.ndarray,
        q_motor_macro: np.ndarray | None = None,
    ) -> None:
        self._model = model
        self._data = model.createData()
        self.params = params
        self._plant = FlexibleJointPlant(model, params, q0, q_motor_macro=q_motor_macro)
        self._q_motor_macro = self._plant.q_motor_macro.copy()
        self._braked: FlexibleJointPlant | None = None
        self._locked_q = np.zeros(model.nq - N_PASSIVE)
        self._reduced_params = PlantParams(
            stiffness=params.stiffness,
            damping_macro=params.damping_macro,
            damping_mini=np.zeros(0),
            dt=params.dt,
            substeps=params.substeps,
            torque_limit=np.zeros(0),
            backend=params.backend,
        )

    @property
    def braked(self) -> bool:
        return self._braked is not None

    @property
    def q(self) -> np.ndarray:
        """Output-side joint angles [rad] (copy)."""
        if self._braked is None:
            return self._plant.q
        return np.concatenate([self._braked.q, self._locked_q])

    @property
    def v(self) -> np.ndarray:
        """Output-side joint velocities [rad/s] (copy); zero on braked joints."""
        if self._braked is None:
            return self._plant.v
        return np.concatenate([self._braked.v, np.zeros(self._locked_q.size)])

    @property
    def q_motor_macro(self) -> np.ndarray:
        """Held motor-side angles of joints 1-3 [rad]."""
        return self._q_motor_macro

    def joint_torques(self, tau: np.ndarray) -> np.ndarray:
        """Measured joint torques [N m], (12,); braked joints report the brake torque."""
        if self._braked is None:
            return self._plant.joint_torques(tau)
        out = np.empty(self._model.nv)
        out[:N_PASSIVE] = self._braked.joint_torques(np.zeros(0))
        out[N_PASSIVE:] = self.brake_torque()
        return out

    def brake_torque(self) -> np.ndarray:
        """tau_brake = H_mM qdd_M + c_m [N m], (9,); zero when released."""
        if self._braked is None:
            return np.zeros(self._locked_q.size)
        b = self._braked
        qdd = np.zeros(self._model.nv)
        qdd[:N_PASSIVE] = b.acceleration(b.q, b.v, np.zeros(0))
        tau = pin.rnea(self._model, self._data, self.q, self.v, qdd)
        return np.array(tau[N_PASSIVE:])

    def engage(self) -> None:
        """Brakes on: qd_m -> 0 with the passive joints' momentum conserved (see module)."""
        if self._braked is not None:
            return
        q, v = self._plant.q, self._plant.v
        M = pin.crba(self._model, self._data, q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        H_M = M[:N_PASSIVE, :N_PASSIVE]  # [kg m^2]
        H_Mm = M[:N_PASSIVE, N_PASSIVE:]
        v_macro = v[:N_PASSIVE] + np.linalg.solve(H_M, H_Mm @ v[N_PASSIVE:])  # [rad/s]
        self._locked_q = q[N_PASSIVE:].copy()
        reduced = lock_mini_arm(self._model, q)
        self._braked = FlexibleJointPlant(
            reduced,
            self._reduced_params,
            q[:N_PASSIVE],
            v0=v_macro,
            q_motor_macro=self._q_motor_macro,
        )

    def release(self) -> None:
        """Brakes off: the full plant continues from the braked state (qd_m = 0)."""
        if self._braked is None:
            return
        self._plant = FlexibleJointPlant(
            self._model, self.params, self.q, v0=self.v, q_motor_macro=self._q_motor_macro
        )
        self._braked = None

    def step(self, tau: np.ndarray) -> None:
        """Advance by ``dt``; ``tau`` (9,) [N m] is applied unless braked (then ignored)."""
        if self._braked is None:
            self._plant.step(tau)
        else:
            self._braked.step(np.zeros(0))
