// The controller step in C++: quantities, path and reference (12), the laws rmc (25), vsc (28)
// and mcc (18), the supervisor's measures and switch, the divergence check and the status
// fields. The Python modules of jem_controller are the reference and carry the equations in
// their docstrings; this file follows them operation by operation. Every buffer is made at
// construction; a step allocates nothing but the text of a switch or divergence reason.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

namespace jem {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Vec9 = Eigen::Matrix<double, 9, 1>;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat3 = Eigen::Matrix3d;
using Mat39 = Eigen::Matrix<double, 3, 9>;
using Mat69 = Eigen::Matrix<double, 6, 9>;
using Mat89 = Eigen::Matrix<double, 8, 9>;
using Mat9 = Eigen::Matrix<double, 9, 9>;

enum class LawId { RMC = 0, VSC = 1, MCC = 2 };
// jem_controller.config.NULL_SPACES: the null-space term of vsc (27) and rmc (24).
enum class NullSpace { Printed = 0, Restricted = 1, RestrictedPrinted = 2 };
enum class SwitchMode { None = 0, Manual = 1, Auto = 2 };
// Order of jem_controller.config.MEASURES and of the Measures fields after det_a.
enum class MeasureId {
  DetARownorm = 0, DetARelative, ASigmaRatio, VsSigmaRatio, HmmSigmaRatio, JmSigmaRatio,
  AxSigmaRatio
};

struct ControllerSettings {
  LawId law = LawId::VSC;
  NullSpace null_space = NullSpace::Printed;
  Vec6 K_p, K_d;
  Vec3 G_M;
  Vec2 G_m;
  Vec9 D_m, d_mc_signed;  // d_mc_signed: -D_mc (damping) or +D_mc (printed)
  Vec3 direction;         // unit vector
  double length_m = 1.0, duration_s = 20.0, start_s = 0.0;
  SwitchMode switch_mode = SwitchMode::None;
  double t_in = 8.0, t_out = 15.0;
  MeasureId measure = MeasureId::VsSigmaRatio;
  std::string measure_name = "vs_sigma_ratio";
  double enter_below = 3e-5, exit_above = 1e-4, min_dwell_s = 1.0;
  double tau_limit = 100.0, ee_pos_error_limit_m = 0.05, ee_ori_error_limit_rad = 0.2;
};

// jem_controller.quantities.Quantities
struct Quantities {
  Vec12 q, v;
  Mat3 H_M;
  Mat39 H_Mm;
  Mat9 H_m;
  Vec3 dH_Mm_qd;
  Vec9 c_m;
  Mat69 J_m;
  Vec6 dJ_qd, ee_velocity;
  Mat39 H_bm;
  Vec3 dH_bm_qd, p_m, ee_position;
  Mat3 ee_rotation;
};

struct SwitchEvent {
  double t;
  int from_mode, to_mode;
  double measure;
  std::string reason;
  Vec3 momentum_hold;
  bool has_hold;
};

// Outputs of one step, laid out for zero-copy views from Python.
struct StepOutput {
  Vec9 tau;
  Eigen::Matrix<double, 10, 1> status;  // jem_msgs_py.status layout
  Vec3 ee_position, ee_position_desired, momentum;
  Eigen::Vector4d ee_quaternion_xyzw, ee_quaternion_desired_xyzw;
  int mode = 1;
  bool switched = false;
  bool diverged = false;
};

class ControllerCore {
 public:
  // The path starts at the tool pose at q_init (v = 0), as the reference does.
  ControllerCore(pinocchio::Model model, const ControllerSettings & settings,
                 const Vec12 & q_init);

  // One control step at time t [s] for the output-side state (q, v); results in output().
  // Throws std::invalid_argument on a non-finite state (the Python wrapper checks first).
  void step(double t, const Eigen::Ref<const Vec12> & q, const Eigen::Ref<const Vec12> & v);

  const StepOutput & output() const { return out_; }
  const Quantities & quantities() const { return Q_; }
  int mode() const { return mode_; }
  double det_a_start() const { return det_a_start_; }
  const std::vector<SwitchEvent> & events() const { return events_; }
  bool has_divergence() const { return diverged_; }
  double divergence_t() const { return divergence_t_; }
  const std::string & divergence_reason() const { return divergence_reason_; }
  bool has_quantities() const { return has_quantities_; }
  // det_a, det_a_rownorm, det_a_relative, a_sigma_ratio, vs_sigma_ratio, hmm_sigma_ratio,
  // jm_sigma_ratio, ax_sigma_ratio at the last step's state (jem_controller.measures).
  Eigen::Matrix<double, 8, 1> all_measures() const;

  // Building blocks: evaluate() is also bound for the agreement tests.
  void evaluate(const Eigen::Ref<const Vec12> & q, const Eigen::Ref<const Vec12> & v);
  Vec9 law_acceleration(LawId law, const Vec6 & ee_acc_ref, const Vec3 & hold) const;

 private:
  void reference(double t, Vec3 & position, Vec6 & velocity, Vec6 & acceleration,
                 double & progress) const;
  void status_measures(double & det, double & jm, double & measure) const;
  double vs_and_jm(double & jm) const;
  Eigen::Matrix<double, 9, 6> J_pinv_from_qr(bool & singular) const;
  double measure_by_id(MeasureId id, double det) const;
  void supervise(double t, double measure);
  std::string divergence_check(const Vec9 & tau, double pos_err, double ori_err) const;

  pinocchio::Model model_;
  pinocchio::Data data_, aux_;
  ControllerSettings s_;
  pinocchio::FrameIndex tool_id_;
  pinocchio::JointIndex mini_root_;
  Eigen::Matrix<double, 6, 12> J_, dJ_;
  Eigen::Matrix<double, 3, 12> Jc_;
  Eigen::Matrix<double, 9, 9> QJ_;  // J_m^T = Q R (full Q), made by evaluate()
  Eigen::Matrix<double, 6, 6> RJ_;
  Vec3 p0_;
  Mat3 R0_;
  double det_a_start_ = 0.0;
  Quantities Q_;
  bool has_quantities_ = false;
  StepOutput out_;
  int base_mode_;
  int mode_;
  bool has_last_switch_ = false;
  double t_last_switch_ = 0.0;
  bool has_hold_ = false;
  Vec3 hold_ = Vec3::Zero();
  std::vector<SwitchEvent> events_;
  bool diverged_ = false;
  double divergence_t_ = 0.0;
  std::string divergence_reason_;
};

// sigma_min / sigma_max of A (0 for a zero matrix), jem_controller.measures.sigma_ratio.
double sigma_ratio(const Eigen::Ref<const Eigen::MatrixXd> & A);

}  // namespace jem
