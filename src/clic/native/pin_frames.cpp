// Pinocchio's computeFrameJacobian, called as the instantiation libpinocchio_default carries.
// frames.hpp is not included: its definitions are inline, so a call would make the compiler
// instantiate the whole algorithm (for the inlining it then does not do) although the library
// already has it, which cost this file 40-60 s and 1.7 GB of the install. The declaration is
// frames.hpp's without its `inline`: an inline function must be defined where it is used, and
// the mangled name, which is what links to the library's symbol, does not depend on it (the
// two declarations differing is harmless on ELF toolchains; tests/test_native.py checks the
// frames and Jacobians against the Python model).
#include "kernel.hpp"

namespace pinocchio {

template<typename Scalar, int Options, template<typename, int> class JointCollectionTpl,
         typename ConfigVectorType, typename Matrix6xLike>
void computeFrameJacobian(const ModelTpl<Scalar, Options, JointCollectionTpl>& model,
                          DataTpl<Scalar, Options, JointCollectionTpl>& data,
                          const Eigen::MatrixBase<ConfigVectorType>& q, const FrameIndex frame_id,
                          const ReferenceFrame reference_frame,
                          const Eigen::MatrixBase<Matrix6xLike>& J);

}  // namespace pinocchio

namespace clic::pin {

void compute_frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                int frame, Matrix6x& J) {
  pinocchio::computeFrameJacobian(m, d, q, (pinocchio::FrameIndex)frame,
                                  pinocchio::LOCAL_WORLD_ALIGNED, J);
}

}  // namespace clic::pin
