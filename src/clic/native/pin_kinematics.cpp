// The light Pinocchio algorithms (kinematics, Jacobians, CRBA, RNEA, the body regressor of one
// link). Arguments are passed as
// the Eigen types Pinocchio instantiates in libpinocchio_default (PINOCCHIO_ENABLE_TEMPLATE_
// INSTANTIATION), so that little is compiled here.
#include "kernel.hpp"

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>  // bodyRegressor only (the joint regressor: pin_regressor.cpp)
#include <pinocchio/algorithm/rnea.hpp>

namespace clic::pin {

using CRef = Eigen::Ref<const Vec>;

void forward_kinematics(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q) {
  pinocchio::forwardKinematics(m, d, CRef(q));
}

void forward_kinematics(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q, const Vec& v,
                        const Vec& a) {
  pinocchio::forwardKinematics(m, d, CRef(q), CRef(v), CRef(a));
}

void update_frame_placements(const pinocchio::Model& m, pinocchio::Data& d) {
  pinocchio::updateFramePlacements(m, d);
}

void update_frame_placement(const pinocchio::Model& m, pinocchio::Data& d, int frame) {
  pinocchio::updateFramePlacement(m, d, (pinocchio::FrameIndex)frame);
}

void joint_jacobians(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q) {
  pinocchio::computeJointJacobians(m, d, CRef(q));
}

void joint_jacobians_time_variation(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                    const Vec& v) {
  pinocchio::computeJointJacobiansTimeVariation(m, d, CRef(q), CRef(v));
}

void frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, int frame, Matrix6x& J) {
  pinocchio::getFrameJacobian(m, d, (pinocchio::FrameIndex)frame, pinocchio::LOCAL_WORLD_ALIGNED, J);
}

Eigen::Vector3d frame_classical_acceleration_lwa(const pinocchio::Model& m, pinocchio::Data& d,
                                                 int frame) {
  return pinocchio::getFrameClassicalAcceleration(m, d, (pinocchio::FrameIndex)frame,
                                                  pinocchio::LOCAL_WORLD_ALIGNED)
      .linear();
}

Vector6 frame_classical_acceleration6_lwa(const pinocchio::Model& m, pinocchio::Data& d,
                                          int frame) {
  return pinocchio::getFrameClassicalAcceleration(m, d, (pinocchio::FrameIndex)frame,
                                                  pinocchio::LOCAL_WORLD_ALIGNED)
      .toVector();
}

void crba(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q) {
  pinocchio::crba(m, d, CRef(q), pinocchio::Convention::WORLD);
}

const Vec& rnea(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q, const Vec& v,
                const Vec& a) {
  return pinocchio::rnea(m, d, CRef(q), CRef(v), CRef(a));
}

Eigen::Matrix<double, 6, 10> body_regressor(const pinocchio::Motion& v, const pinocchio::Motion& a) {
  return pinocchio::bodyRegressor(v, a);
}

}  // namespace clic::pin
