// The Python model reaches the kernel as Pinocchio's own serialisation of it (boost, heavy).
#include "kernel.hpp"

#include <pinocchio/serialization.hpp>

namespace clic::pin {

pinocchio::Model model_from_string(const std::string& text) {
  pinocchio::Model m;
  m.loadFromString(text);
  return m;
}

}  // namespace clic::pin
