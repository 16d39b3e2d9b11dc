// Python bindings of the compiled core (nanobind). Sizes and finiteness are checked here and
// in the constructors, once per call at the boundary; the step itself checks nothing else.
#include <cstdint>
#include <string>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "chain.hpp"
#include "closed_loop.hpp"
#include "controller.hpp"
#include "plant.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using jem::ChainDescription;
using jem::ControllerCore;
using jem::ControllerSettings;
using jem::PlantCore;
using jem::PlantSettings;

namespace {

// The model, built once from the Python model's arrays and shared by copy.
struct Chain {
  pinocchio::Model model;
};

using OutBuffer = nb::ndarray<double, nb::numpy, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using RecordBuffer =
  nb::ndarray<double, nb::numpy, nb::shape<-1, jem::kRecSize>, nb::c_contig, nb::device::cpu>;
using FlagBuffer = nb::ndarray<std::int32_t, nb::numpy, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

// Layout of the flat output buffer of ControllerCore.step_into, in this order.
constexpr int kTau = 0, kStatus = 9, kEePos = 19, kEeQuat = 22, kEePosDes = 26, kEeQuatDes = 29,
              kMomentum = 33, kOutSize = 36;

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "Compiled plant and controller steps of the JEM-RMS/SFA suite (reference: Python).";
  m.attr("OUTPUT_SIZE") = kOutSize;
  m.attr("OUTPUT_LAYOUT") = nb::make_tuple(
    nb::make_tuple("tau", kTau, 9), nb::make_tuple("status", kStatus, 10),
    nb::make_tuple("ee_position", kEePos, 3), nb::make_tuple("ee_quaternion_xyzw", kEeQuat, 4),
    nb::make_tuple("ee_position_desired", kEePosDes, 3),
    nb::make_tuple("ee_quaternion_desired_xyzw", kEeQuatDes, 4),
    nb::make_tuple("momentum", kMomentum, 3));

  nb::class_<Chain>(m, "Chain", "A revolute chain rebuilt from a pin.Model's arrays.")
    .def(
      "__init__",
      [](Chain * self, std::vector<int> parents, std::vector<int> kinds,
         std::vector<Eigen::Vector3d> axes, std::vector<Eigen::Matrix4d> placements,
         std::vector<double> masses, std::vector<Eigen::Vector3d> levers,
         std::vector<Eigen::Matrix3d> rotational, std::vector<std::string> names,
         int tool_parent, const Eigen::Matrix4d & tool_placement) {
        ChainDescription d;
        d.parents = std::move(parents);
        for (int k : kinds) {
          if (k < 0 || k > 3) throw std::invalid_argument("chain: unknown joint kind");
          d.kinds.push_back(static_cast<jem::JointKind>(k));
        }
        d.axes = std::move(axes);
        d.placements = std::move(placements);
        d.masses = std::move(masses);
        d.levers = std::move(levers);
        d.rotational = std::move(rotational);
        d.names = std::move(names);
        d.tool_parent = tool_parent;
        d.tool_placement = tool_placement;
        new (self) Chain{jem::build_model(d)};
      },
      "parents"_a, "kinds"_a, "axes"_a, "placements"_a, "masses"_a, "levers"_a, "rotational"_a,
      "names"_a, "tool_parent"_a, "tool_placement"_a)
    .def_prop_ro("nv", [](const Chain & c) { return c.model.nv; });

  nb::class_<PlantCore>(m, "PlantCore", "RK4 step of the flexible-joint plant (eq. 17).")
    .def(
      "__init__",
      [](PlantCore * self, const Chain & chain, const Eigen::Vector3d & stiffness,
         const Eigen::Vector3d & damping_macro, const Eigen::VectorXd & damping_mini, double dt,
         int substeps, const Eigen::VectorXd & q0, const Eigen::VectorXd & v0,
         const Eigen::Vector3d & q_motor_macro) {
        PlantSettings s{stiffness, damping_macro, damping_mini, dt, substeps};
        new (self) PlantCore(chain.model, s, q0, v0, q_motor_macro);
      },
      "chain"_a, "stiffness"_a, "damping_macro"_a, "damping_mini"_a, "dt"_a, "substeps"_a,
      "q0"_a, "v0"_a, "q_motor_macro"_a)
    .def("step", &PlantCore::step, "tau"_a, "Advance by dt with tau held.")
    .def(
      "acceleration",
      [](PlantCore & p, const Eigen::VectorXd & q, const Eigen::VectorXd & v,
         const Eigen::VectorXd & tau) {
        Eigen::VectorXd out(p.nv());
        p.acceleration(q, v, tau, out);
        return out;
      },
      "q"_a, "v"_a, "tau"_a)
    .def("joint_torques_into", &PlantCore::joint_torques, "tau"_a, "out"_a)
    // Copies of the state into caller buffers (no allocation on the hot path).
    .def(
      "state_into",
      [](const PlantCore & p, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> v) {
        if (q.size() != p.nv() || v.size() != p.nv()) {
          throw std::invalid_argument("plant: state buffers have the wrong size");
        }
        q = p.q();
        v = p.v();
      },
      "q"_a, "v"_a)
    .def_prop_ro("q", [](const PlantCore & p) { return Eigen::VectorXd(p.q()); })
    .def_prop_ro("v", [](const PlantCore & p) { return Eigen::VectorXd(p.v()); })
    .def_prop_ro("steps", &PlantCore::steps)
    .def_prop_ro("actuator_work", &PlantCore::actuator_work)
    .def_prop_ro("dissipated_energy", &PlantCore::dissipated_energy)
    .def("kinetic_energy", &PlantCore::kinetic_energy)
    .def("spring_energy", &PlantCore::spring_energy);

  nb::enum_<jem::LawId>(m, "Law").value("rmc", jem::LawId::RMC).value("vsc", jem::LawId::VSC)
    .value("mcc", jem::LawId::MCC);
  nb::enum_<jem::NullSpace>(m, "NullSpace")
    .value("printed", jem::NullSpace::Printed).value("restricted", jem::NullSpace::Restricted)
    .value("restricted_printed", jem::NullSpace::RestrictedPrinted);
  nb::enum_<jem::SwitchMode>(m, "SwitchMode")
    .value("none", jem::SwitchMode::None).value("manual", jem::SwitchMode::Manual)
    .value("auto", jem::SwitchMode::Auto);

  nb::class_<ControllerSettings>(m, "ControllerSettings", "jem_controller.config, flattened.")
    .def(nb::init<>())
    .def_rw("law", &ControllerSettings::law)
    .def_rw("null_space", &ControllerSettings::null_space)
    .def_rw("K_p", &ControllerSettings::K_p)
    .def_rw("K_d", &ControllerSettings::K_d)
    .def_rw("G_M", &ControllerSettings::G_M)
    .def_rw("G_m", &ControllerSettings::G_m)
    .def_rw("D_m", &ControllerSettings::D_m)
    .def_rw("d_mc_signed", &ControllerSettings::d_mc_signed)
    .def_rw("direction", &ControllerSettings::direction)
    .def_rw("length_m", &ControllerSettings::length_m)
    .def_rw("duration_s", &ControllerSettings::duration_s)
    .def_rw("start_s", &ControllerSettings::start_s)
    .def_rw("switch_mode", &ControllerSettings::switch_mode)
    .def_rw("t_in", &ControllerSettings::t_in)
    .def_rw("t_out", &ControllerSettings::t_out)
    .def_prop_rw(
      "measure", [](const ControllerSettings & s) { return s.measure_name; },
      [](ControllerSettings & s, const std::string & name) {
        static const char * names[] = {"det_a_rownorm",   "det_a_relative", "a_sigma_ratio",
                                       "vs_sigma_ratio",  "hmm_sigma_ratio", "jm_sigma_ratio",
                                       "ax_sigma_ratio"};
        for (int i = 0; i < 7; ++i) {
          if (name == names[i]) {
            s.measure = static_cast<jem::MeasureId>(i);
            s.measure_name = name;
            return;
          }
        }
        throw std::invalid_argument("unknown measure " + name);
      })
    .def_rw("enter_below", &ControllerSettings::enter_below)
    .def_rw("exit_above", &ControllerSettings::exit_above)
    .def_rw("min_dwell_s", &ControllerSettings::min_dwell_s)
    .def_rw("tau_limit", &ControllerSettings::tau_limit)
    .def_rw("ee_pos_error_limit_m", &ControllerSettings::ee_pos_error_limit_m)
    .def_rw("ee_ori_error_limit_rad", &ControllerSettings::ee_ori_error_limit_rad);

  m.attr("RECORD_SIZE") = jem::kRecSize;
  m.attr("RECORD_LAYOUT") = nb::make_tuple(
    nb::make_tuple("q", jem::kRecQ, 12), nb::make_tuple("v", jem::kRecV, 12),
    nb::make_tuple("q_motor", jem::kRecQMotor, 12), nb::make_tuple("v_motor", jem::kRecVMotor, 12),
    nb::make_tuple("effort", jem::kRecEffort, 12), nb::make_tuple("output", jem::kRecOut, kOutSize));
  m.def(
    "run_closed_loop",
    [](PlantCore & plant, ControllerCore & controller, OutBuffer tau,
       const jem::Vec9 & torque_limit, long k0, long n_states, std::int64_t dt_ns,
       std::int64_t first_ns, RecordBuffer rec, FlagBuffer flags, long n) {
      if (tau.shape(0) != 9) throw std::invalid_argument("closed loop: tau must have 9 entries");
      if (plant.nv() != 12) throw std::invalid_argument("closed loop: the plant needs 12 joints");
      if (n < 0 || n > long(rec.shape(0)) || n > long(flags.shape(0))) {
        throw std::invalid_argument("closed loop: n exceeds the record buffers");
      }
      if (!(dt_ns > 0) || k0 < 0 || k0 >= n_states) {
        throw std::invalid_argument("closed loop: bad step span");
      }
      Eigen::Map<jem::Vec9> tau_io(tau.data());
      jem::Vec9 applied = tau_io;
      jem::LoopStop stop;
      long done;
      {
        // Pure C++ on buffers the caller keeps alive: other Python threads may run meanwhile.
        nb::gil_scoped_release release;
        done = jem::run_closed_loop(plant, controller, applied, torque_limit,
                                    jem::LoopSpan{k0, n_states, dt_ns, first_ns}, n, rec.data(),
                                    flags.data(), stop);
      }
      tau_io = applied;
      return nb::make_tuple(done, int(stop));
    },
    "plant"_a, "controller"_a, "tau"_a, "torque_limit"_a, "k0"_a, "n_states"_a, "dt_ns"_a,
    "first_ns"_a, "record"_a, "flags"_a, "n"_a,
    "Up to n closed-loop steps from state k0 into record rows (RECORD_LAYOUT) and flags "
    "(as step_into's); tau: the applied torque, in and out. Returns (steps, stop): stop 0 "
    "count, 1 end, 2 diverged, 3 effort refused, 4 non-finite state (step not recorded).");

  nb::class_<ControllerCore>(m, "ControllerCore", "One controller step per measured state.")
    .def(
      "__init__",
      [](ControllerCore * self, const Chain & chain, const ControllerSettings & s,
         const jem::Vec12 & q_init) { new (self) ControllerCore(chain.model, s, q_init); },
      "chain"_a, "settings"_a, "q_init"_a)
    .def(
      "step_into",
      [](ControllerCore & c, double t, const Eigen::Ref<const jem::Vec12> & q,
         const Eigen::Ref<const jem::Vec12> & v, OutBuffer out) {
        if (out.shape(0) != kOutSize) throw std::invalid_argument("output buffer size");
        c.step(t, q, v);
        const auto & o = c.output();
        double * b = out.data();
        Eigen::Map<jem::Vec9>(b + kTau) = o.tau;
        Eigen::Map<Eigen::Matrix<double, 10, 1>>(b + kStatus) = o.status;
        Eigen::Map<jem::Vec3>(b + kEePos) = o.ee_position;
        Eigen::Map<Eigen::Vector4d>(b + kEeQuat) = o.ee_quaternion_xyzw;
        Eigen::Map<jem::Vec3>(b + kEePosDes) = o.ee_position_desired;
        Eigen::Map<Eigen::Vector4d>(b + kEeQuatDes) = o.ee_quaternion_desired_xyzw;
        Eigen::Map<jem::Vec3>(b + kMomentum) = o.momentum;
        // mode in bits 0-1, switched bit 2, diverged bit 3
        return o.mode | (o.switched ? 4 : 0) | (o.diverged ? 8 : 0);
      },
      "t"_a, "q"_a, "v"_a, "out"_a,
      "Step at time t for state (q, v); outputs into ``out`` (OUTPUT_LAYOUT); returns flags.")
    .def_prop_ro("mode", &ControllerCore::mode)
    .def_prop_ro("det_a_start", &ControllerCore::det_a_start)
    .def(
      "last_event",
      [](const ControllerCore & c) {
        const auto & e = c.events().back();
        return nb::make_tuple(e.t, e.from_mode, e.to_mode, e.measure, e.reason,
                              e.has_hold ? nb::cast(Eigen::Vector3d(e.momentum_hold)) : nb::none());
      },
      "The newest switch: (t, from, to, measure, reason, momentum hold or None).")
    .def(
      "event",
      [](const ControllerCore & c, size_t i) {
        if (i >= c.events().size()) throw nb::index_error("no such switch event");
        const auto & e = c.events()[i];
        return nb::make_tuple(e.t, e.from_mode, e.to_mode, e.measure, e.reason,
                              e.has_hold ? nb::cast(Eigen::Vector3d(e.momentum_hold)) : nb::none());
      },
      "i"_a, "Switch i, as last_event gives the newest.")
    .def_prop_ro("event_count", [](const ControllerCore & c) { return c.events().size(); })
    .def(
      "divergence",
      [](const ControllerCore & c) -> nb::object {
        if (!c.has_divergence()) return nb::none();
        return nb::make_tuple(c.divergence_t(), c.divergence_reason());
      },
      "(t, reason) of the latched divergence, or None.")
    .def_prop_ro("has_quantities", &ControllerCore::has_quantities)
    .def("all_measures", &ControllerCore::all_measures)
    .def(
      "evaluate",
      [](ControllerCore & c, const jem::Vec12 & q, const jem::Vec12 & v) {
        c.evaluate(q, v);
        const auto & Q = c.quantities();
        nb::dict d;
        d["H_M"] = Eigen::Matrix3d(Q.H_M);
        d["H_Mm"] = Eigen::MatrixXd(Q.H_Mm);
        d["H_m"] = Eigen::MatrixXd(Q.H_m);
        d["dH_Mm_qd"] = Eigen::Vector3d(Q.dH_Mm_qd);
        d["c_m"] = Eigen::VectorXd(Q.c_m);
        d["J_m"] = Eigen::MatrixXd(Q.J_m);
        d["dJ_qd"] = Eigen::VectorXd(Q.dJ_qd);
        d["ee_velocity"] = Eigen::VectorXd(Q.ee_velocity);
        d["H_bm"] = Eigen::MatrixXd(Q.H_bm);
        d["dH_bm_qd"] = Eigen::Vector3d(Q.dH_bm_qd);
        d["p_m"] = Eigen::Vector3d(Q.p_m);
        d["ee_position"] = Eigen::Vector3d(Q.ee_position);
        d["ee_rotation"] = Eigen::Matrix3d(Q.ee_rotation);
        return d;
      },
      "q"_a, "v"_a, "Quantities at (q, v) as a dict (for the agreement tests).");
}
