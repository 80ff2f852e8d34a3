// Pinocchio's computeFrameJacobian (a heavy template family: a file of its own).
#include "kernel.hpp"

#include <pinocchio/algorithm/frames.hpp>

namespace clic::pin {

void compute_frame_jacobian_lwa(const pinocchio::Model& m, pinocchio::Data& d, const Vec& q,
                                int frame, Matrix6x& J) {
  pinocchio::computeFrameJacobian(m, d, q, (pinocchio::FrameIndex)frame,
                                  pinocchio::LOCAL_WORLD_ALIGNED, J);
}

}  // namespace clic::pin
