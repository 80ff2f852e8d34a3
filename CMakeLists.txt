# clic's compiled kernel (src/clic/native/*.cpp) as the extension module clic.native._kernel,
# built by scikit-build-core when the package is installed (pyproject.toml). It links against
# the Pinocchio of the installed `pin` wheel, found through its CMake config in cmeel.prefix.
cmake_minimum_required(VERSION 3.18...3.31)
project(${SKBUILD_PROJECT_NAME} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(nanobind CONFIG REQUIRED)

# the pin wheel's prefix (and cmeel-eigen's, cmeel-urdfdom-headers') holds pinocchioConfig.cmake
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE cmeel_status ERROR_QUIET)
if(NOT cmeel_status EQUAL 0 OR CMEEL_PREFIX STREQUAL "")
  message(FATAL_ERROR "clic: cmeel was not found; the `pin` wheel must be installed to build the kernel")
endif()
string(REPLACE ":" ";" CMEEL_PREFIX "${CMEEL_PREFIX}")
list(APPEND CMAKE_PREFIX_PATH ${CMEEL_PREFIX})
set(Boost_NO_WARN_NEW_VERSIONS ON)
find_package(pinocchio 4.1.0 EXACT CONFIG REQUIRED)

set(KERNEL src/clic/native)
# the Pinocchio algorithms apart (pin_*.cpp): no compiler process needs more than ~2 GB; the two
# whose headers define them inline are called by declaration (pin_frames.cpp, pin_regressor.cpp)
nanobind_add_module(_kernel NB_STATIC NOMINSIZE
  ${KERNEL}/bindings.cpp ${KERNEL}/robot.cpp ${KERNEL}/controller.cpp ${KERNEL}/loop.cpp
  ${KERNEL}/pin_kinematics.cpp ${KERNEL}/pin_regressor.cpp ${KERNEL}/pin_frames.cpp
  ${KERNEL}/pin_serialization.cpp ${KERNEL}/cartesian.cpp ${KERNEL}/smallest_eigenvalue.cpp
  ${KERNEL}/motion.cpp)
target_link_libraries(_kernel PRIVATE pinocchio::pinocchio_default)
target_compile_definitions(_kernel PRIVATE CLIC_PINOCCHIO_VERSION="${pinocchio_VERSION}")

# libpinocchio_default lies in site-packages/cmeel.prefix/lib; the module in site-packages/clic/native
set(kernel_rpath "$ORIGIN/../../cmeel.prefix/lib")
foreach(prefix IN LISTS CMEEL_PREFIX)
  list(APPEND kernel_rpath "${prefix}/lib")  # builds that run in place (editable rebuilds)
endforeach()
set_target_properties(_kernel PROPERTIES INSTALL_RPATH "${kernel_rpath}")
install(TARGETS _kernel LIBRARY DESTINATION clic/native)
