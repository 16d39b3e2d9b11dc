// A Pinocchio model rebuilt in C++ from the arrays that describe a Python pin.Model.
//
// The Python side loads and checks the URDF (jem_description.model) and may change the
// model afterwards (a reduced model with the mini arm locked, a controller model with other
// parameters). Rather than parse the URDF a second time, the binding receives the model
// itself as arrays: per joint its parent, type, axis, placement and inertia, plus the tool
// frame. The same joint types give the same arithmetic as the Python model, so the compiled
// and the reference steps agree to round-off.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/model.hpp>

namespace jem {

// Joint types of a revolute chain, as pinocchio's shortname() gives them.
enum class JointKind { RX, RY, RZ, RevoluteUnaligned };

struct ChainDescription {
  std::vector<int> parents;                     // parent joint id of joints 1..n (0: universe)
  std::vector<JointKind> kinds;                 // joint type
  std::vector<Eigen::Vector3d> axes;            // axis (RevoluteUnaligned only)
  std::vector<Eigen::Matrix4d> placements;      // joint placement in its parent [m]
  std::vector<double> masses;                   // [kg]
  std::vector<Eigen::Vector3d> levers;          // CoM in the joint frame [m]
  std::vector<Eigen::Matrix3d> rotational;      // inertia about the CoM [kg m^2]
  std::vector<std::string> names;
  int tool_parent = -1;                         // joint carrying the tool frame (-1: none)
  Eigen::Matrix4d tool_placement = Eigen::Matrix4d::Identity();
};

// The model; gravity zero (orbit). Throws std::invalid_argument on an inconsistent description.
pinocchio::Model build_model(const ChainDescription & chain);

}  // namespace jem
