// Pinocchio's joint-torque regressor, called as the instantiation libpinocchio_default carries.
// regressor.hpp is not included, for the reason pin_frames.cpp gives (the file took 44 s and
// 1.8 GB, 34 s of them instantiating a body the library has, now 10 s); the declaration is
// regressor.hpp's without its `inline`, as there.
#include "kernel.hpp"

namespace pinocchio {

template<typename Scalar, int Options, template<typename, int> class JointCollectionTpl,
         typename ConfigVectorType, typename TangentVectorType1, typename TangentVectorType2>
typename DataTpl<Scalar, Options, JointCollectionTpl>::MatrixXs& computeJointTorqueRegressor(
    const ModelTpl<Scalar, Options, JointCollectionTpl>& model,
    DataTpl<Scalar, Options, JointCollectionTpl>& data, const Eigen::MatrixBase<ConfigVectorType>& q,
    const Eigen::MatrixBase<TangentVectorType1>& v, const Eigen::MatrixBase<TangentVectorType2>& a);

}  // namespace pinocchio

namespace clic::pin {

const Mat& joint_torque_regressor(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                  const Vec& v, const Vec& a) {
  return pinocchio::computeJointTorqueRegressor(m, d, q, v, a);
}

}  // namespace clic::pin
