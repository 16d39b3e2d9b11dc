// The flexible-joint plant step in C++: the same equations, integrator and accumulators as
// jem_dynamics_sim.dynamics.FlexibleJointPlant (the reference, whose docstring carries the
// math). All buffers are allocated at construction; a step allocates nothing.
#pragma once

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

namespace jem {

constexpr int kPassive = 3;  // joints 1-3: passive, flexible

struct PlantSettings {
  Eigen::Vector3d stiffness;     // K_M [N m/rad]
  Eigen::Vector3d damping_macro; // D_M [N m s/rad]
  Eigen::VectorXd damping_mini;  // D_m (n - 3) [N m s/rad]
  double dt = 1e-3;              // [s]
  int substeps = 1;
};

class PlantCore {
 public:
  PlantCore(pinocchio::Model model, const PlantSettings & settings, const Eigen::VectorXd & q0,
            const Eigen::VectorXd & v0, const Eigen::Vector3d & q_motor_macro);

  // Advance by dt with tau (n - 3) [N m] held (RK4). Throws std::invalid_argument on a size
  // mismatch or a non-finite entry, leaving the state untouched.
  void step(const Eigen::Ref<const Eigen::VectorXd> & tau);
  // qdd of eq. (17) at (q, v) with actuator torque tau.
  void acceleration(const Eigen::Ref<const Eigen::VectorXd> & q,
                    const Eigen::Ref<const Eigen::VectorXd> & v,
                    const Eigen::Ref<const Eigen::VectorXd> & tau, Eigen::Ref<Eigen::VectorXd> out);
  // Joint torques on the output links (n): spring + damper on 1-3, tau on the rest.
  void joint_torques(const Eigen::Ref<const Eigen::VectorXd> & tau,
                     Eigen::Ref<Eigen::VectorXd> out) const;

  double kinetic_energy();
  double spring_energy() const;

  int nv() const { return n_; }
  long steps() const { return steps_; }
  const Eigen::VectorXd & q() const { return q_; }
  const Eigen::VectorXd & v() const { return v_; }
  const Eigen::Vector3d & q_motor_macro() const { return q_motor_macro_; }
  double actuator_work() const { return work_tau_; }
  double dissipated_energy() const { return work_damping_; }

 private:
  pinocchio::Model model_;
  pinocchio::Data data_;
  int n_;
  PlantSettings settings_;
  Eigen::Vector3d q_motor_macro_;
  Eigen::VectorXd K_, D_, Kqmot_, tau_full_, bias_;
  Eigen::VectorXd q_, v_;
  // RK4 stage buffers
  Eigen::VectorXd q2_, v2_, q3_, v3_, q4_, v4_, a1_, a2_, a3_, a4_, dv1_, dv2_, dv3_, dv4_, tj_, vs_;
  double h_;
  long steps_ = 0;
  double work_tau_ = 0.0;      // [J]
  double work_damping_ = 0.0;  // [J]
};

}  // namespace jem
