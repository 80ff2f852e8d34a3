// Pinocchio's joint-torque regressor (a heavy template family: a file of its own).
#include "kernel.hpp"

#include <pinocchio/algorithm/regressor.hpp>

namespace clic::pin {

const Mat& joint_torque_regressor(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                  const Vec& v, const Vec& a) {
  return pinocchio::computeJointTorqueRegressor(m, d, q, v, a);
}

Eigen::Matrix<double, 6, 10> body_regressor(const pinocchio::Motion& v, const pinocchio::Motion& a) {
  return pinocchio::bodyRegressor(v, a);
}

}  // namespace clic::pin
