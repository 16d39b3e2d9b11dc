#include "chain.hpp"

#include <stdexcept>

#include <pinocchio/multibody/joint/joints.hpp>
#include <pinocchio/multibody/frame.hpp>

namespace jem {

namespace {

pinocchio::SE3 to_se3(const Eigen::Matrix4d & H) {
  return pinocchio::SE3(H.topLeftCorner<3, 3>(), H.topRightCorner<3, 1>());
}

pinocchio::JointModel joint_model(JointKind kind, const Eigen::Vector3d & axis) {
  switch (kind) {
    case JointKind::RX: return pinocchio::JointModelRX();
    case JointKind::RY: return pinocchio::JointModelRY();
    case JointKind::RZ: return pinocchio::JointModelRZ();
    case JointKind::RevoluteUnaligned: return pinocchio::JointModelRevoluteUnaligned(axis);
  }
  throw std::invalid_argument("chain: unknown joint kind");
}

}  // namespace

pinocchio::Model build_model(const ChainDescription & chain) {
  const std::size_t n = chain.parents.size();
  if (chain.kinds.size() != n || chain.axes.size() != n || chain.placements.size() != n ||
      chain.masses.size() != n || chain.levers.size() != n || chain.rotational.size() != n ||
      chain.names.size() != n) {
    throw std::invalid_argument("chain: the per-joint arrays differ in length");
  }
  pinocchio::Model model;
  for (std::size_t i = 0; i < n; ++i) {
    const int parent = chain.parents[i];
    if (parent < 0 || static_cast<std::size_t>(parent) > i) {
      throw std::invalid_argument("chain: joint " + chain.names[i] + " has an invalid parent");
    }
    const auto jid = model.addJoint(
      static_cast<pinocchio::JointIndex>(parent), joint_model(chain.kinds[i], chain.axes[i]),
      to_se3(chain.placements[i]), chain.names[i]);
    // Set, not appended: appending to the zero inertia would round the lever (m c / m).
    model.inertias[jid] =
      pinocchio::Inertia(chain.masses[i], chain.levers[i], pinocchio::Symmetric3(chain.rotational[i]));
  }
  if (chain.tool_parent >= 0) {
    if (static_cast<std::size_t>(chain.tool_parent) > n) {
      throw std::invalid_argument("chain: the tool frame has an invalid parent joint");
    }
    model.addFrame(pinocchio::Frame(
      "tool", static_cast<pinocchio::JointIndex>(chain.tool_parent), to_se3(chain.tool_placement),
      pinocchio::OP_FRAME));
  }
  model.gravity.setZero();
  return model;
}

}  // namespace jem
