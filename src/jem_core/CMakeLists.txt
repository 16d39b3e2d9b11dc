# jem_core: the plant and controller steps against Pinocchio's C++ API, as the Python
# extension module jem_core._core (nanobind).
#
# From PyPI wheels (the default, `pip install src/jem_core` or `make install`): Pinocchio,
# Eigen and urdfdom headers come from the cmeel wheels, found under cmeel.prefix.
# On a full ROS 2 install (colcon): Pinocchio from ros-jazzy-pinocchio, nanobind from pip;
# see docs/performance.md.
cmake_minimum_required(VERSION 3.18)
project(jem_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# The cmeel prefix of the running interpreter (empty when Pinocchio is not a pip wheel).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import cmeel; print(cmeel.__path__[0] + '.prefix')"
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(CMEEL_PREFIX AND EXISTS "${CMEEL_PREFIX}")
  list(PREPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
endif()
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)

find_package(pinocchio REQUIRED)
find_package(nanobind CONFIG REQUIRED)

nanobind_add_module(_core NB_DOMAIN jem_core NOMINSIZE
  src/chain.cpp src/plant.cpp src/controller.cpp src/closed_loop.cpp src/bindings.cpp)
target_include_directories(_core PRIVATE src)
target_link_libraries(_core PRIVATE pinocchio::pinocchio_default)
# Portable optimisation: x86-64-v2 runs on any x86-64 of the last 15 years (no -march=native,
# the module must run on other machines than the one that built it).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(_core PRIVATE -O3 -march=x86-64-v2)
else()
  target_compile_options(_core PRIVATE -O3)
endif()
if(SKBUILD)
  # pip: the module lives in site-packages/jem_core/, Pinocchio's libraries in
  # site-packages/cmeel.prefix/lib (without this RPATH the import fails unless pinocchio
  # was imported first).
  set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
  install(TARGETS _core LIBRARY DESTINATION jem_core)
else()
  # colcon / plain CMake: a Python package under the install prefix, Pinocchio from the
  # system (ros-jazzy-pinocchio); the install's setup script puts it on PYTHONPATH.
  set(JEM_PYTHON_DIR "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/site-packages")
  set_target_properties(_core PROPERTIES INSTALL_RPATH_USE_LINK_PATH TRUE)
  install(TARGETS _core LIBRARY DESTINATION "${JEM_PYTHON_DIR}/jem_core")
  install(DIRECTORY jem_core/ DESTINATION "${JEM_PYTHON_DIR}/jem_core" FILES_MATCHING PATTERN "*.py")
endif()
