// The light Pinocchio algorithms (kinematics, Jacobians, CRBA, RNEA, the body regressor of one
// link). Arguments are passed as the Eigen types Pinocchio instantiates in libpinocchio_default
// (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION), so that little is compiled here. For trees of joints
// about one axis of their frame (every robot clic ships but finger_edu), the velocity, RNEA, CRBA
// and joint-torque regressor recursions also run on placements computed before (velocity_pass,
// rnea_pass, crba_pass, joint_torque_regressor_pass):
// Pinocchio's operations in Pinocchio's order, so their results are its own to the bit on a build
// that contracts multiply-adds as libpinocchio_default does (tests/test_native.py), without the
// sines, cosines and SE3 products of a new pass.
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

int axis_component(const pinocchio::Model& m, int joint) {
  const std::string name = m.joints[joint].shortname();
  static const char* const AXES[6] = {"JointModelPX", "JointModelPY", "JointModelPZ",
                                      "JointModelRX", "JointModelRY", "JointModelRZ"};
  for (int k = 0; k < 6; ++k)
    if (name == AXES[k]) return k;
  return -1;
}

// the motion `value` along the axis component k (S value for a joint of axis_component k)
static pinocchio::Motion along(int k, double value) {
  pinocchio::Motion m = pinocchio::Motion::Zero();
  m.toVector()[k] = value;
  return m;
}

// ForwardKinematicSecondStep with a = 0 on kept placements: v_i = S v_i + liMi^-1 v_parent,
// a_i = S 0 + c + v_i x S v_i + liMi^-1 a_parent with c = 0 (the same operations, in its order)
void velocity_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
                   const decltype(pinocchio::Data::liMi)& liMi, const Vec& v) {
  d.v[0].setZero();
  d.a[0].setZero();
  for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)m.njoints; ++i) {
    const pinocchio::JointIndex parent = m.parents[i];
    const pinocchio::Motion vj = along(axis[i], v[m.idx_vs[i]]);
    d.v[i] = vj;
    if (parent > 0) d.v[i] += liMi[i].actInv(d.v[parent]);
    d.a[i] = d.v[i] ^ vj;
    d.a[i] += liMi[i].actInv(d.a[parent]);
  }
}

// RneaForwardStep's motions of joint i on kept placements, which computeJointTorqueRegressor's
// forward step shares: v_i = S v_i + liMi^-1 v_parent, a_gf_i = v_i x S v_i + S a_i +
// liMi^-1 a_gf_parent (c = 0), in their order of operations
// (inlined: a call per joint in the two hottest recursions costs 0.4 % of a Case 1 tick)
[[gnu::always_inline]] static inline void forward_motions(
    const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
    const decltype(pinocchio::Data::liMi)& liMi, const Vec& v, const Vec& a,
    pinocchio::JointIndex i) {
  const pinocchio::JointIndex parent = m.parents[i];
  const pinocchio::Motion vj = along(axis[i], v[m.idx_vs[i]]);
  d.v[i] = vj;
  if (parent > 0) d.v[i] += liMi[i].actInv(d.v[parent]);
  d.a_gf[i] = d.v[i] ^ vj;
  d.a_gf[i] += along(axis[i], a[m.idx_vs[i]]);
  d.a_gf[i] += liMi[i].actInv(d.a_gf[parent]);
}

// RneaForwardStep and RneaBackwardStep on kept placements, in their order of operations
const Vec& rnea_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
                     const decltype(pinocchio::Data::liMi)& liMi, const Vec& v, const Vec& a) {
  const pinocchio::JointIndex nj = (pinocchio::JointIndex)m.njoints;
  d.tau.setZero();
  d.v[0].setZero();
  d.a_gf[0] = -m.gravity;
  for (pinocchio::JointIndex i = 1; i < nj; ++i) {
    forward_motions(m, d, axis, liMi, v, a, i);
    m.inertias[i].__mult__(d.v[i], d.h[i]);
    m.inertias[i].__mult__(d.a_gf[i], d.f[i]);
    d.f[i] += d.v[i].cross(d.h[i]);
  }
  for (pinocchio::JointIndex i = nj - 1; i > 0; --i) {
    const pinocchio::JointIndex parent = m.parents[i];
    d.tau[m.idx_vs[i]] += d.f[i].toVector()[axis[i]];
    if (parent > 0) d.f[parent] += liMi[i].act(d.f[i]);
  }
  d.tau.array() += m.armature.array() * a.array();  // the rotor inertias, as rnea
  return d.tau;
}

// computeJointTorqueRegressor on kept placements, in its order of operations: its forward step is
// RneaForwardStep's motions; backwards, each body's regressor bodyRegressor(v_i, a_gf_i) gives
// row axis[j] (S_j^T of it, a copy) to every joint j that supports the body, moved to j's parent
// by forceSet::se3Action(liMi[j]) as it goes
const Mat& joint_torque_regressor_pass(const pinocchio::Model& m, pinocchio::Data& d,
                                       const std::vector<int>& axis,
                                       const decltype(pinocchio::Data::liMi)& liMi, const Vec& v,
                                       const Vec& a) {
  const pinocchio::JointIndex nj = (pinocchio::JointIndex)m.njoints;
  d.v[0].setZero();
  d.a_gf[0] = -m.gravity;
  d.jointTorqueRegressor.setZero();
  for (pinocchio::JointIndex i = 1; i < nj; ++i) {
    forward_motions(m, d, axis, liMi, v, a, i);
  }
  for (pinocchio::JointIndex i = nj - 1; i > 0; --i) {
    pinocchio::bodyRegressor(d.v[i], d.a_gf[i], d.bodyRegressor);
    for (pinocchio::JointIndex j = i; j > 0; j = m.parents[j]) {
      d.jointTorqueRegressor.block<1, 10>(m.idx_vs[j], 10 * ((Eigen::Index)i - 1)) =
          d.bodyRegressor.row(axis[j]);
      if (m.parents[j] > 0) pinocchio::forceSet::se3Action(liMi[j], d.bodyRegressor, d.bodyRegressor);
    }
  }
  return d.jointTorqueRegressor;
}

// CrbaWorldConventionForwardStep and BackwardStep on kept placements, in their order (a joint
// of axis_component >= 0 has one velocity and no mimic)
void crba_pass(const pinocchio::Model& m, pinocchio::Data& d, const std::vector<int>& axis,
               const decltype(pinocchio::Data::oMi)& oMi) {
  const pinocchio::JointIndex nj = (pinocchio::JointIndex)m.njoints;
  d.oYcrb[0].setZero();
  for (pinocchio::JointIndex i = 1; i < nj; ++i) {
    d.J.middleCols<1>(m.idx_vs[i]) = oMi[i].act(along(axis[i], 1.0)).toVector();
    d.oYcrb[i] = oMi[i].act(m.inertias[i]);
  }
  for (pinocchio::JointIndex i = nj - 1; i > 0; --i) {
    const int iv = m.idx_vs[i];
    auto J_cols = d.J.middleCols<1>(iv);
    auto Ag_cols = d.Ag.middleCols<1>(iv);
    pinocchio::motionSet::inertiaAction(d.oYcrb[i], J_cols, Ag_cols);
    d.M.block(iv, iv, 1, d.nvSubtree[i]).noalias() =
        J_cols.transpose() * d.Ag.middleCols(iv, d.nvSubtree[i]);
    d.oYcrb[m.parents[i]] += d.oYcrb[i];
  }
  d.M.diagonal() += m.armature;
}

void joint_jacobians_time_variation(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                    const Vec& v) {
  pinocchio::computeJointJacobiansTimeVariation(m, d, CRef(q), CRef(v));
}

// JointJacobiansTimeVariationForwardStep on kept placements, in its order: d.v, d.ov, d.J, d.dJ
// as Pinocchio's, and d.liMi, d.oMi the kept ones (what the frame Jacobians read after it)
void joint_jacobians_time_variation_pass(const pinocchio::Model& m, pinocchio::Data& d,
                                         const std::vector<int>& axis,
                                         const decltype(pinocchio::Data::liMi)& liMi,
                                         const decltype(pinocchio::Data::oMi)& oMi, const Vec& v) {
  d.v[0].setZero();
  for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)m.njoints; ++i) {
    const pinocchio::JointIndex parent = m.parents[i];
    d.liMi[i] = liMi[i];
    d.oMi[i] = oMi[i];
    d.v[i] = along(axis[i], v[m.idx_vs[i]]);
    if (parent > 0) d.v[i] += liMi[i].actInv(d.v[parent]);
    auto J_cols = d.J.middleCols<1>(m.idx_vs[i]);
    auto dJ_cols = d.dJ.middleCols<1>(m.idx_vs[i]);
    J_cols = oMi[i].act(along(axis[i], 1.0)).toVector();
    d.ov[i] = oMi[i].act(d.v[i]);
    pinocchio::motionSet::motionAction(d.ov[i], J_cols, dJ_cols);
  }
}

void frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, int frame, Matrix6x& J) {
  pinocchio::getFrameJacobian(m, d, (pinocchio::FrameIndex)frame, pinocchio::LOCAL_WORLD_ALIGNED, J);
}

// getFrameJacobian's LOCAL_WORLD_ALIGNED translation of data.J (details::translateJointJacobian),
// its linear rows only and in its order of operations: v - p x w along the frame's support, p the
// frame's origin (the same product oMi * placement updateFramePlacement stores in oMf). The
// closure Jacobian needs no angular rows, no 6 x nv zeroing and copy per point, no SE3 product.
void frame_point_jacobian(const pinocchio::Model& m, const pinocchio::Data& d, int frame, bool subtract,
                          Eigen::Ref<Mat> J3) {
  const pinocchio::JointIndex joint = m.frames[frame].parentJoint;
  const Eigen::Vector3d& p = d.oMf[frame].translation();
  for (Eigen::Index j = m.idx_vExtendeds[joint] + m.nvExtendeds[joint] - 1; j >= 0;
       j = d.non_mimic_parents_fromRow[(size_t)j]) {
    const auto col = d.J.col(j);
    const Eigen::Vector3d lin = col.head<3>() - p.cross(col.tail<3>());
    const Eigen::Index c = d.idx_vExtended_to_idx_v_fromRow[(size_t)j];
    if (subtract) J3.col(c) -= lin;
    else J3.col(c) = lin;
  }
}

void frame_jacobian_time_variation_lwa(const pinocchio::Model& m, pinocchio::Data& d, int frame,
                                       Matrix6x& dJ) {
  pinocchio::getFrameJacobianTimeVariation(m, d, (pinocchio::FrameIndex)frame,
                                           pinocchio::LOCAL_WORLD_ALIGNED, dJ);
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
