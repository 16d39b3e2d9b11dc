#include "plant.hpp"

#include <stdexcept>
#include <string>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/energy.hpp>

namespace jem {

PlantCore::PlantCore(pinocchio::Model model, const PlantSettings & settings,
                     const Eigen::VectorXd & q0, const Eigen::VectorXd & v0,
                     const Eigen::Vector3d & q_motor_macro)
    : model_(std::move(model)), data_(model_), n_(model_.nv), settings_(settings),
      q_motor_macro_(q_motor_macro) {
  if (model_.nq != n_ || n_ < kPassive) {
    throw std::invalid_argument("plant: needs a chain of >= 3 revolute joints");
  }
  if (settings_.damping_mini.size() != n_ - kPassive) {
    throw std::invalid_argument("plant: damping_mini does not match the actuated joints");
  }
  if (q0.size() != n_ || v0.size() != n_) {
    throw std::invalid_argument("plant: q0 and v0 must have nv entries");
  }
  if (settings_.substeps < 1 || !(settings_.dt > 0.0)) {
    throw std::invalid_argument("plant: dt must be > 0 and substeps >= 1");
  }
  K_ = Eigen::VectorXd::Zero(n_);
  K_.head<kPassive>() = settings_.stiffness;
  D_.resize(n_);
  D_ << settings_.damping_macro, settings_.damping_mini;
  Kqmot_ = Eigen::VectorXd::Zero(n_);
  Kqmot_.head<kPassive>() = settings_.stiffness.cwiseProduct(q_motor_macro_);
  tau_full_ = Eigen::VectorXd::Zero(n_);
  for (auto * x : {&bias_, &q2_, &v2_, &q3_, &v3_, &q4_, &v4_, &a1_, &a2_, &a3_, &a4_, &dv1_,
                   &dv2_, &dv3_, &dv4_, &tj_, &vs_}) {
    x->setZero(n_);
  }
  q_ = q0;
  v_ = v0;
  h_ = settings_.dt / settings_.substeps;
}

void PlantCore::acceleration(const Eigen::Ref<const Eigen::VectorXd> & q,
                             const Eigen::Ref<const Eigen::VectorXd> & v,
                             const Eigen::Ref<const Eigen::VectorXd> & tau,
                             Eigen::Ref<Eigen::VectorXd> out) {
  if (q.size() != n_ || v.size() != n_ || tau.size() != n_ - kPassive || out.size() != n_) {
    throw std::invalid_argument("plant: acceleration arguments have the wrong size");
  }
  Eigen::VectorXd tj = Eigen::VectorXd::Zero(n_);
  tj.tail(n_ - kPassive) = tau;
  tj = (tj.array() + Kqmot_.array() - K_.array() * q.array() - D_.array() * v.array()).matrix();
  out = pinocchio::aba(model_, data_, q, v, tj, pinocchio::Convention::WORLD);
}

void PlantCore::step(const Eigen::Ref<const Eigen::VectorXd> & tau) {
  if (tau.size() != n_ - kPassive) {
    throw std::invalid_argument("plant: tau must have " + std::to_string(n_ - kPassive) +
                                " entries, got " + std::to_string(tau.size()));
  }
  if (!tau.allFinite()) {
    throw std::invalid_argument("plant: tau has a NaN or Inf entry");
  }
  tau_full_.tail(n_ - kPassive) = tau;
  bias_ = tau_full_ + Kqmot_;
  const double h = h_, hh = 0.5 * h_, h6 = h_ / 6.0;
  double w_tau = 0.0, w_d = 0.0;
  // Same operation order as the reference (bias - K q - D v, stage by stage), so the two
  // agree to the last bits but for the dot products.
  auto stage = [this](const Eigen::VectorXd & q, const Eigen::VectorXd & v, Eigen::VectorXd & dv,
                      Eigen::VectorXd & a) {
    dv = D_.cwiseProduct(v);  // damper torques [N m]
    tj_ = (bias_.array() - K_.array() * q.array() - dv.array()).matrix();
    a = pinocchio::aba(model_, data_, q, v, tj_, pinocchio::Convention::WORLD);  // as the reference
  };
  for (int s = 0; s < settings_.substeps; ++s) {
    stage(q_, v_, dv1_, a1_);
    q2_ = q_ + hh * v_;
    v2_ = v_ + hh * a1_;
    stage(q2_, v2_, dv2_, a2_);
    q3_ = q_ + hh * v2_;
    v3_ = v_ + hh * a2_;
    stage(q3_, v3_, dv3_, a3_);
    q4_ = q_ + h * v3_;
    v4_ = v_ + h * a3_;
    stage(q4_, v4_, dv4_, a4_);
    // Work of tau and of the dampers as extra ODE states, same RK4 weights [W].
    vs_ = v_ + 2.0 * (v2_ + v3_) + v4_;
    w_tau += h6 * tau_full_.dot(vs_);
    w_d += h6 * (dv1_.dot(v_) + 2.0 * (dv2_.dot(v2_) + dv3_.dot(v3_)) + dv4_.dot(v4_));
    q_ = q_ + h6 * vs_;
    v_ = v_ + h6 * (a1_ + 2.0 * (a2_ + a3_) + a4_);
  }
  work_tau_ += w_tau;
  work_damping_ += w_d;
  ++steps_;
}

void PlantCore::joint_torques(const Eigen::Ref<const Eigen::VectorXd> & tau,
                              Eigen::Ref<Eigen::VectorXd> out) const {
  if (tau.size() != n_ - kPassive || out.size() != n_) {
    throw std::invalid_argument("plant: joint_torques arguments have the wrong size");
  }
  out.tail(n_ - kPassive) = tau;
  out.head<kPassive>() =
    -settings_.stiffness.cwiseProduct(q_.head<kPassive>() - q_motor_macro_) -
    settings_.damping_macro.cwiseProduct(v_.head<kPassive>());
}

double PlantCore::kinetic_energy() {
  return pinocchio::computeKineticEnergy(model_, data_, q_, v_);
}

double PlantCore::spring_energy() const {
  const Eigen::Vector3d dq = q_.head<kPassive>() - q_motor_macro_;
  return 0.5 * dq.dot(settings_.stiffness.cwiseProduct(dq));
}

}  // namespace jem
