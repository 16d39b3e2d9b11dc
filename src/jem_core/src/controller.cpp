#include "controller.hpp"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/spatial/explog.hpp>

namespace jem {

namespace {

constexpr double kTimeEps = 1e-9;  // [s], jem_controller.supervisor.TIME_EPS
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
const auto kLWA = pinocchio::LOCAL_WORLD_ALIGNED;

std::string format(const char * fmt, ...) __attribute__((format(printf, 1, 2)));
std::string format(const char * fmt, ...) {
  char buf[256];
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(buf, sizeof buf, fmt, args);
  va_end(args);
  return buf;
}

// s, ds/dtau, d^2s/dtau^2 of the rest-to-rest quintic (jem_controller.path.quintic).
void quintic(double tau, double & s, double & ds, double & dds) {
  tau = std::min(std::max(tau, 0.0), 1.0);
  const double t2 = tau * tau;
  const double t3 = t2 * tau;
  s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
  ds = 30.0 * t2 * ((1.0 - tau) * (1.0 - tau));
  dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
}

template <typename Mat>
Mat row_normalised(const Mat & A) {
  Mat out = A;
  for (Eigen::Index i = 0; i < A.rows(); ++i) {
    const double n = A.row(i).norm();
    if (n != 0.0) out.row(i) /= n;
  }
  return out;
}

template <typename Mat>
double ratio_of(const Mat & A) {
  const auto s = Eigen::JacobiSVD<Mat>(A).singularValues();
  return s(0) > 0.0 ? s(s.size() - 1) / s(0) : 0.0;
}

// A^+ = A^T (A A^T)^{-1} = Q R^{-T} from A^T = Q R (jem_controller.laws.base.right_pinv), fixed
// sizes, no heap. ``singular`` is set where R has an exact zero on its diagonal: numpy's solve
// raises there, and the reference turns that into a non-finite torque.
template <int R, int N>
Eigen::Matrix<double, N, R> right_pinv_fixed(const Eigen::Matrix<double, R, N> & A, bool & singular) {
  const Eigen::HouseholderQR<Eigen::Matrix<double, N, R>> qr(A.transpose());
  const Eigen::Matrix<double, N, R> Q = qr.householderQ() * Eigen::Matrix<double, N, R>::Identity();
  const Eigen::Matrix<double, R, R> Rm = qr.matrixQR().template topRows<R>().template triangularView<Eigen::Upper>();
  if ((Rm.diagonal().array() == 0.0).any()) singular = true;
  return Rm.template triangularView<Eigen::Upper>().solve(Q.transpose()).transpose();
}

Eigen::Vector4d quaternion_xyzw(const Mat3 & R) {
  const Eigen::Quaterniond q(R);
  return q.coeffs();  // Eigen stores (x, y, z, w)
}

}  // namespace

double sigma_ratio(const Eigen::Ref<const Eigen::MatrixXd> & A) {
  return ratio_of(Eigen::MatrixXd(A));
}

ControllerCore::ControllerCore(pinocchio::Model model, const ControllerSettings & settings,
                               const Vec12 & q_init)
    : model_(std::move(model)), data_(model_), aux_(model_), s_(settings) {
  if (model_.nq != 12 || model_.nv != 12) {
    throw std::invalid_argument("controller: the model must have 12 revolute joints");
  }
  if (!model_.existFrame("tool")) throw std::invalid_argument("controller: no frame 'tool'");
  tool_id_ = model_.getFrameId("tool");
  mini_root_ = 4;  // j4: the first joint of the mini arm
  if (!q_init.allFinite()) throw std::invalid_argument("q_init: non-finite value");
  evaluate(q_init, Vec12::Zero());
  p0_ = Q_.ee_position;
  R0_ = Q_.ee_rotation;
  Eigen::Matrix<double, 9, 9> A;
  A << Q_.J_m, Q_.H_Mm;
  det_a_start_ = A.partialPivLu().determinant();
  has_quantities_ = false;
  base_mode_ = s_.law == LawId::RMC ? 0 : 1;
  mode_ = base_mode_;
  events_.reserve(64);
}

void ControllerCore::evaluate(const Eigen::Ref<const Vec12> & q, const Eigen::Ref<const Vec12> & v) {
  Q_.q = q;
  Q_.v = v;
  const auto v_m = v.tail<9>();
  const auto & M = pinocchio::crba(model_, data_, q);  // upper triangle only
  Q_.H_M = M.topLeftCorner<3, 3>().selfadjointView<Eigen::Upper>();
  Q_.H_m = M.block<9, 9>(3, 3).selfadjointView<Eigen::Upper>();
  Q_.H_Mm = M.block<3, 9>(0, 3);
  // C(q, v) with the kinematics, the joint Jacobians and their time variation as by-products.
  const auto & C = pinocchio::computeCoriolisMatrix(model_, data_, q, v);
  Q_.c_m = C.bottomRows<9>() * v;  // C(q, v) v: the nonlinear effects at zero gravity [N m]
  // dM/dt = C + C^T: (C_Mm + C_mM^T) qd_m [N m]
  Q_.dH_Mm_qd = C.block<3, 9>(0, 3) * v_m + C.block<9, 3>(3, 0).transpose() * v_m;
  pinocchio::updateFramePlacement(model_, data_, tool_id_);
  J_.setZero();
  pinocchio::getFrameJacobian(model_, data_, tool_id_, kLWA, J_);
  Q_.ee_position = data_.oMf[tool_id_].translation();
  Q_.ee_rotation = data_.oMf[tool_id_].rotation();
  dJ_.setZero();
  pinocchio::getFrameJacobianTimeVariation(model_, data_, tool_id_, kLWA, dJ_);
  Q_.dJ_qd = dJ_ * v;

  Jc_.setZero();
  pinocchio::jacobianSubtreeCenterOfMass(model_, data_, mini_root_, Jc_);
  const double mass = data_.mass[mini_root_];  // [kg]
  Q_.H_bm = mass * Jc_.rightCols<9>();         // [kg m]
  // (d/dt J_c)[:, m] qd_m by polarisation of the CoM acceleration at zero joint acceleration.
  Vec12 x = Vec12::Zero();
  x.tail<9>() = v_m;
  const Vec12 zero = Vec12::Zero();
  auto com_acc = [&](const Vec12 & vv) -> Vec3 {
    pinocchio::centerOfMass(model_, aux_, q, vv, zero, true);
    return aux_.oMi[mini_root_].rotation() * aux_.acom[mini_root_];
  };
  const Vec3 drift = 0.25 * (com_acc(v + x) - com_acc(v - x));
  Q_.dH_bm_qd = mass * drift;  // [N]
  Q_.J_m = J_.rightCols<9>();
  Q_.ee_velocity = J_ * v;
  Q_.p_m = Q_.H_bm * v_m;
  // J_m^T = Q R, shared by the measures and the laws' J_m^+ (right_pinv_fixed's form).
  const Eigen::HouseholderQR<Eigen::Matrix<double, 9, 6>> qr(Q_.J_m.transpose());
  QJ_ = qr.householderQ();
  RJ_ = qr.matrixQR().topRows<6>().triangularView<Eigen::Upper>();
  has_quantities_ = true;
}

void ControllerCore::reference(double t, Vec3 & position, Vec6 & velocity, Vec6 & acceleration,
                               double & progress) const {
  const double T = s_.duration_s;
  double s, ds, dds;
  quintic((t - s_.start_s) / T, s, ds, dds);
  const Vec3 u = s_.direction * s_.length_m;  // [m]
  velocity.setZero();
  acceleration.setZero();
  velocity.head<3>() = u * (ds / T);           // [m/s]
  acceleration.head<3>() = u * (dds / (T * T));  // [m/s^2]
  position = p0_ + s * u;
  progress = s;
}

double ControllerCore::measure_by_id(MeasureId id, double det) const {
  const Quantities & Q = Q_;
  Eigen::Matrix<double, 9, 9> A;
  A << Q.J_m, Q.H_Mm;
  switch (id) {
    case MeasureId::DetARelative:
      return det_a_start_ == 0.0 ? kNaN : std::abs(det / det_a_start_);
    case MeasureId::DetARownorm: {
      const Vec9 norms = A.rowwise().norm();
      return (norms.array() > 0.0).all() ? std::abs(det) / norms.prod() : 0.0;
    }
    case MeasureId::ASigmaRatio: return ratio_of(row_normalised(A));
    case MeasureId::HmmSigmaRatio: return ratio_of(row_normalised(Q.H_Mm));
    case MeasureId::JmSigmaRatio: return ratio_of(RJ_);
    case MeasureId::AxSigmaRatio: {
      Mat89 Ax;
      Ax << Q.J_m, Q.H_bm.bottomRows<2>();
      return ratio_of(row_normalised(Ax));
    }
    case MeasureId::VsSigmaRatio: {
      double jm;
      return vs_and_jm(jm);
    }
  }
  return kNaN;
}

double ControllerCore::vs_and_jm(double & jm) const {
  // J_m^T = Q R (evaluate): J_m has the singular values of R, and the last three columns of
  // the full Q span ker J_m when J_m has full rank; H_Mm N_J has the singular values of
  // H_Mm V2 for any orthonormal basis V2 of ker J_m (jem_controller.measures._vs_ratio).
  const auto sJ = Eigen::JacobiSVD<Eigen::Matrix<double, 6, 6>>(RJ_).singularValues();
  jm = sJ(0) > 0.0 ? sJ(5) / sJ(0) : 0.0;
  int rank = 0;
  if (sJ(0) > 0.0) {
    for (int i = 0; i < 6; ++i) rank += sJ(i) > sJ(0) * 1e-12 ? 1 : 0;
  }
  if (rank == 6) {  // the usual case: a 3x3 H_Mm V2
    const Mat3 HV2 = Q_.H_Mm * QJ_.rightCols<3>();
    return ratio_of(row_normalised(HV2));
  }
  // Rank-deficient J_m: its kernel is larger than Q's complement; take it from an SVD.
  const Eigen::JacobiSVD<Eigen::Matrix<double, 9, 6>, Eigen::FullPivHouseholderQRPreconditioner>
    svd(Q_.J_m.transpose(), Eigen::ComputeFullU);
  const Eigen::MatrixXd HV2 = Q_.H_Mm * svd.matrixU().rightCols(9 - rank);
  return sigma_ratio(row_normalised(HV2));
}

void ControllerCore::status_measures(double & det, double & jm, double & measure) const {
  Eigen::Matrix<double, 9, 9> A;
  A << Q_.J_m, Q_.H_Mm;
  det = A.partialPivLu().determinant();
  if (s_.measure == MeasureId::VsSigmaRatio) {
    measure = vs_and_jm(jm);
    return;
  }
  jm = ratio_of(RJ_);  // J_m^T = Q R: the singular values of J_m
  measure = s_.measure == MeasureId::JmSigmaRatio ? jm : measure_by_id(s_.measure, det);
}

Eigen::Matrix<double, 8, 1> ControllerCore::all_measures() const {
  Eigen::Matrix<double, 8, 1> m;
  Eigen::Matrix<double, 9, 9> A;
  A << Q_.J_m, Q_.H_Mm;
  const double det = A.partialPivLu().determinant();
  m << det, measure_by_id(MeasureId::DetARownorm, det), measure_by_id(MeasureId::DetARelative, det),
    measure_by_id(MeasureId::ASigmaRatio, det), measure_by_id(MeasureId::VsSigmaRatio, det),
    measure_by_id(MeasureId::HmmSigmaRatio, det), measure_by_id(MeasureId::JmSigmaRatio, det),
    measure_by_id(MeasureId::AxSigmaRatio, det);
  return m;
}

void ControllerCore::supervise(double t, double measure) {
  bool want_mcc = false;
  std::string reason;
  const bool in_mcc = mode_ == 2;
  const bool dwell_ok = !has_last_switch_ || t - t_last_switch_ >= s_.min_dwell_s - kTimeEps;
  if (s_.switch_mode == SwitchMode::Manual) {
    want_mcc = s_.t_in - kTimeEps <= t && t <= s_.t_out + kTimeEps;
    reason = format("manual window [%g, %g] s", s_.t_in, s_.t_out);
  } else if (s_.switch_mode == SwitchMode::Auto) {
    want_mcc = in_mcc;
    if (std::isfinite(measure)) {
      if (!in_mcc && measure < s_.enter_below && dwell_ok) {
        want_mcc = true;
        reason = format("%s %.6g < %g", s_.measure_name.c_str(), measure, s_.enter_below);
      } else if (in_mcc && measure > s_.exit_above && dwell_ok) {
        want_mcc = false;
        reason = format("%s %.6g > %g", s_.measure_name.c_str(), measure, s_.exit_above);
      }
    }
  }
  const int new_mode = want_mcc ? 2 : base_mode_;
  out_.switched = false;
  if (new_mode == mode_) return;
  has_hold_ = new_mode == 2;
  if (has_hold_) hold_ = Q_.p_m;  // sample and hold p_bar = p_m(t_in)
  events_.push_back(SwitchEvent{t, mode_, new_mode, measure, reason, hold_, has_hold_});
  mode_ = new_mode;
  has_last_switch_ = true;
  t_last_switch_ = t;
  out_.switched = true;
}

Eigen::Matrix<double, 9, 6> ControllerCore::J_pinv_from_qr(bool & singular) const {
  if ((RJ_.diagonal().array() == 0.0).any()) singular = true;
  return RJ_.triangularView<Eigen::Upper>().solve(QJ_.leftCols<6>().transpose()).transpose();
}

Vec9 ControllerCore::law_acceleration(LawId law, const Vec6 & aref, const Vec3 & hold) const {
  const Quantities & Q = Q_;
  const auto qd_M = Q.v.head<3>();
  bool singular = false;
  Vec9 qdd;
  // jem_controller.laws.vsc / .rmc: the bracket is the task-priority one for "restricted",
  // the printed one otherwise; the inverse is the printed one for "printed" only.
  const bool priority_rhs = s_.null_space == NullSpace::Restricted;
  const bool printed_inverse = s_.null_space == NullSpace::Printed;
  if (law == LawId::VSC) {  // (26)-(27)
    const Eigen::Matrix<double, 9, 6> J_pinv = J_pinv_from_qr(singular);
    const Mat9 N_J = Mat9::Identity() - J_pinv * Q.J_m;
    const Vec9 primary = J_pinv * (aref - Q.dJ_qd);
    const Vec3 wrench =
      priority_rhs ? Vec3(s_.G_M.cwiseProduct(qd_M) - Q.dH_Mm_qd - Q.H_Mm * primary)
                   : Vec3(s_.G_M.cwiseProduct(qd_M) - Q.dH_Mm_qd + Q.H_Mm * (J_pinv * Q.dJ_qd));
    Eigen::Matrix<double, 9, 3> inverse;
    if (printed_inverse) {
      inverse = right_pinv_fixed(Q.H_Mm, singular);
    } else {
      inverse = right_pinv_fixed(Mat39(Q.H_Mm * N_J), singular);
    }
    qdd = primary + N_J * (inverse * wrench);
  } else if (law == LawId::RMC) {  // (23)-(24)
    const Eigen::Matrix<double, 9, 3> H_pinv = right_pinv_fixed(Q.H_Mm, singular);
    const Mat9 N_H = Mat9::Identity() - H_pinv * Q.H_Mm;
    const Vec9 primary = H_pinv * (s_.G_M.cwiseProduct(qd_M) - Q.dH_Mm_qd);
    const Vec6 task = priority_rhs ? Vec6(aref - Q.dJ_qd - Q.J_m * primary)
                                   : Vec6(aref - Q.dJ_qd + Q.J_m * (H_pinv * Q.dH_Mm_qd));
    Eigen::Matrix<double, 9, 6> inverse;
    if (printed_inverse) {
      inverse = J_pinv_from_qr(singular);
    } else {
      inverse = right_pinv_fixed(Mat69(Q.J_m * N_H), singular);
    }
    qdd = primary + N_H * (inverse * task);
  } else {  // mcc (18)-(20)
    Mat89 A;
    A << Q.J_m, Q.H_bm.bottomRows<2>();
    Vec8 rhs;
    const Vec2 wrench = s_.G_m.cwiseProduct(hold.tail<2>() - Q.p_m.tail<2>());  // (20) [N]
    rhs << aref - Q.dJ_qd, wrench - Q.dH_bm_qd.tail<2>();
    const Eigen::Matrix<double, 9, 8> A_pinv = right_pinv_fixed(A, singular);
    qdd = A_pinv * rhs;
  }
  if (singular) qdd.setConstant(kNaN);
  return qdd;
}

std::string ControllerCore::divergence_check(const Vec9 & tau, double pos_err,
                                             double ori_err) const {
  for (int i = 0; i < 9; ++i) {
    if (!std::isfinite(tau(i))) return format("non-finite torque on j%d", i + 4);
  }
  Eigen::Index i;
  tau.cwiseAbs().maxCoeff(&i);
  if (std::abs(tau(i)) > s_.tau_limit) {
    return format("torque %.1f N m on j%d beyond the limit %g N m", tau(i), int(i) + 4,
                  s_.tau_limit);
  }
  if (!std::isfinite(pos_err) || pos_err > s_.ee_pos_error_limit_m) {
    return format("end-effector position error %.4g m beyond %g m", pos_err,
                  s_.ee_pos_error_limit_m);
  }
  if (!std::isfinite(ori_err) || ori_err > s_.ee_ori_error_limit_rad) {
    return format("end-effector orientation error %.4g rad beyond %g rad", ori_err,
                  s_.ee_ori_error_limit_rad);
  }
  return {};
}

void ControllerCore::step(double t, const Eigen::Ref<const Vec12> & q,
                          const Eigen::Ref<const Vec12> & v) {
  if (!q.allFinite()) throw std::invalid_argument("q: non-finite value");
  if (!v.allFinite()) throw std::invalid_argument("v: non-finite value");
  evaluate(q, v);
  double det, jm, measure;
  status_measures(det, jm, measure);
  Vec3 ref_pos;
  Vec6 ref_vel, ref_acc;
  double progress;
  reference(t, ref_pos, ref_vel, ref_acc, progress);
  if (s_.law == LawId::MCC) {
    supervise(t, measure);
  } else {
    out_.switched = false;
  }
  // Eq. (12): dV_e^ref = dV_e^d + K_d (V_e^d - V_e) + K_p (xi_e^d - xi_e)
  const Vec3 ori_error = pinocchio::log3(R0_ * Q_.ee_rotation.transpose());  // [rad]
  Vec6 pose_error;
  pose_error << ref_pos - Q_.ee_position, ori_error;
  const Vec6 aref = ref_acc + s_.K_d.cwiseProduct(ref_vel - Q_.ee_velocity) +
                    s_.K_p.cwiseProduct(pose_error);
  const LawId law = mode_ == 0 ? LawId::RMC : (mode_ == 1 ? LawId::VSC : LawId::MCC);
  const Vec9 qdd = law_acceleration(law, aref, hold_);
  const auto qd_m = Q_.v.tail<9>();
  Vec9 tau = Q_.H_m * qdd + (s_.D_m + s_.d_mc_signed).cwiseProduct(qd_m) + Q_.c_m;  // [N m]

  const double pos_err = (ref_pos - Q_.ee_position).norm();
  const double ori_err = ori_error.norm();
  if (!diverged_) {
    std::string why = divergence_check(tau, pos_err, ori_err);
    if (!why.empty()) {
      diverged_ = true;
      divergence_t_ = t;
      divergence_reason_ = std::move(why);
    }
  }
  const double tau_max = tau.allFinite() ? tau.cwiseAbs().maxCoeff() : kInf;
  if (diverged_) tau.setZero();  // never command a diverged torque; the run stops

  out_.tau = tau;
  out_.mode = mode_;
  out_.diverged = diverged_;
  auto & st = out_.status;
  st << double(mode_), measure, det, jm, pos_err, ori_err, progress, tau_max, t,
    diverged_ ? 1.0 : 0.0;
  out_.ee_position = Q_.ee_position;
  out_.ee_position_desired = ref_pos;
  out_.momentum = Q_.p_m;
  out_.ee_quaternion_xyzw = quaternion_xyzw(Q_.ee_rotation);
  out_.ee_quaternion_desired_xyzw = quaternion_xyzw(R0_);
}

}  // namespace jem
