#include "closed_loop.hpp"

#include <cmath>

namespace jem {

long run_closed_loop(PlantCore & plant, ControllerCore & controller, Vec9 & tau,
                     const Vec9 & torque_limit, const LoopSpan & span, long n, double * rec,
                     std::int32_t * flags, LoopStop & stop) {
  using Row12 = Eigen::Map<Vec12>;
  stop = LoopStop::Count;
  for (long i = 0; i < n; ++i) {
    const long k = span.k0 + i;
    const Vec12 q = plant.q();
    const Vec12 v = plant.v();
    // Controller.step raises on a non-finite state: leave that step to the Python path.
    if (!q.allFinite() || !v.allFinite()) {
      stop = LoopStop::NonFinite;
      return i;
    }
    double * row = rec + i * kRecSize;
    // Sensors.measure without noise or quantisation: the state, the held motor side on
    // j1-3 (zero velocity there), the joint torques for the torque of the coming step.
    Row12(row + kRecQ) = q;
    Row12(row + kRecV) = v;
    Row12 q_motor(row + kRecQMotor), v_motor(row + kRecVMotor);
    q_motor = q;
    q_motor.head<kPassive>() = plant.q_motor_macro();
    v_motor = v;
    v_motor.head<kPassive>().setZero();
    Row12 effort(row + kRecEffort);
    plant.joint_torques(tau, effort);

    // step_time_s: (stamp - first) * 1e-9 with the integers exact, as in Python.
    const double t = double(k * span.dt_ns - span.first_ns) * 1e-9;
    controller.step(t, q, v);
    const StepOutput & o = controller.output();
    double * b = row + kRecOut;
    Eigen::Map<Vec9>(b + 0) = o.tau;
    Eigen::Map<Eigen::Matrix<double, 10, 1>>(b + 9) = o.status;
    Eigen::Map<Vec3>(b + 19) = o.ee_position;
    Eigen::Map<Eigen::Vector4d>(b + 22) = o.ee_quaternion_xyzw;
    Eigen::Map<Vec3>(b + 26) = o.ee_position_desired;
    Eigen::Map<Eigen::Vector4d>(b + 29) = o.ee_quaternion_desired_xyzw;
    Eigen::Map<Vec3>(b + 33) = o.momentum;
    flags[i] = o.mode | (o.switched ? 4 : 0) | (o.diverged ? 8 : 0);

    if (o.diverged) {
      stop = LoopStop::Diverged;
      return i + 1;
    }
    if (k + 1 >= span.n_states) {
      stop = LoopStop::End;
      return i + 1;
    }
    // PlantSetup.applied_tau: effort_values' checks (finite, |tau_i| <= limit_i).
    for (int j = 0; j < 9; ++j) {
      if (!std::isfinite(o.tau(j)) || std::abs(o.tau(j)) > torque_limit(j)) {
        stop = LoopStop::Refused;
        return i + 1;
      }
    }
    tau = o.tau;
    plant.step(tau);
  }
  return n;
}

}  // namespace jem
