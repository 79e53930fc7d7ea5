# The compiled kernel `twin_kernel` (src/twin_kernel.cpp), built by scikit-build-core at
# `pip install .`; the pure-Python package `twin` (with models/ as twin/models) is copied into
# the wheel by scikit-build-core itself (pyproject.toml, tool.scikit-build.wheel.packages).
#
# TWIN_KERNEL=AUTO (default) builds the kernel when a C++ compiler, the Python headers,
# nanobind and libpinocchio's CMake package are found, and skips it with a warning otherwise,
# so the package still installs and runs on the Python kernel; ON requires it (any missing
# piece is an error); OFF skips it:  pip install . -Ccmake.define.TWIN_KERNEL=OFF
cmake_minimum_required(VERSION 3.18)
project(twin_kernel LANGUAGES NONE)
include(CheckLanguage)

# The FMU shim (src/fmu_shim.c), the binary of twin.build_fmu's FMUs in front of pythonfmu's: it
# adds fmi2SetRealInputDerivatives. Needs a C compiler and dlfcn (64-bit Linux, pythonfmu's
# linux64 binary); skipped with a warning otherwise, and the FMUs read their input one step late.
check_language(C)
if(CMAKE_C_COMPILER AND CMAKE_SYSTEM_NAME STREQUAL "Linux")
  enable_language(C)
endif()
if(CMAKE_C_COMPILER AND CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CMAKE_SIZEOF_VOID_P EQUAL 8)
  add_library(twin_fmu_shim MODULE src/fmu_shim.c)
  set_target_properties(twin_fmu_shim PROPERTIES C_STANDARD 99 C_VISIBILITY_PRESET hidden)
  target_link_libraries(twin_fmu_shim PRIVATE ${CMAKE_DL_LIBS})
  # inside the package, beside twin/fmu/build.py (twin.fmu.build.shim_library)
  install(TARGETS twin_fmu_shim LIBRARY DESTINATION twin/fmu)
else()
  message(WARNING "twin_fmu_shim: no C compiler or not 64-bit Linux; twin.build_fmu's FMUs get no input "
                  "derivatives (they follow reference_acceleration one communication step late)")
endif()

set(TWIN_KERNEL "AUTO" CACHE STRING "Build the compiled kernel: AUTO, ON or OFF")
set_property(CACHE TWIN_KERNEL PROPERTY STRINGS AUTO ON OFF)

if(TWIN_KERNEL STREQUAL "OFF")
  message(STATUS "twin_kernel: not built (TWIN_KERNEL=OFF); twin runs on its Python kernel")
  return()
endif()

# Without one of its pieces the kernel is skipped (AUTO) or the build stops (ON).
macro(twin_kernel_missing what)
  if(TWIN_KERNEL STREQUAL "ON")
    message(FATAL_ERROR "twin_kernel: ${what} and TWIN_KERNEL=ON")
  endif()
  message(WARNING "twin_kernel: ${what}; the compiled kernel is not built and twin runs on its "
                  "Python kernel (install g++, cmake and the Python headers, then reinstall)")
  return()
endmacro()

check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  twin_kernel_missing("no C++ compiler found")
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
# No -march=native: the kernel must keep libpinocchio's (generic x86-64) Eigen alignment.

find_package(Python 3.10 COMPONENTS Interpreter Development.Module)
if(NOT Python_Development.Module_FOUND)
  twin_kernel_missing("the Python development headers were not found")
endif()
# libpinocchio's wheel (a build requirement, pinned with the runtime `pin`) keeps its headers,
# libraries and CMake configuration under site-packages/cmeel.prefix.
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE cmeel_failed)
if(cmeel_failed)
  twin_kernel_missing("`python -m cmeel cmake` failed (libpinocchio's wheel is not in the build environment)")
endif()
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE nanobind_failed)
if(nanobind_failed)
  twin_kernel_missing("`python -m nanobind --cmake_dir` failed (nanobind is not in the build environment)")
endif()
list(APPEND CMAKE_PREFIX_PATH "${cmeel_prefix}")
find_package(nanobind CONFIG QUIET)
if(NOT nanobind_FOUND)
  twin_kernel_missing("nanobind's CMake package was not found in ${nanobind_DIR}")
endif()
find_package(pinocchio 4.1.0 EXACT CONFIG QUIET)
if(NOT pinocchio_FOUND)
  twin_kernel_missing("Pinocchio 4.1.0's CMake package (or one of its dependencies) was not found in ${cmeel_prefix}")
endif()

nanobind_add_module(twin_kernel NB_STATIC src/twin_kernel.cpp)
# the URDF parser builds the model from the facility's URDF text, as the Python side does
target_link_libraries(twin_kernel PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_parsers)
# The kernel builds no geometry: without Pinocchio's collision switches its URDF header does not
# pull in coal's headers, a fifth of the kernel's compile time (the model's types do not change).
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(twin_kernel PRIVATE -UPINOCCHIO_WITH_COLLISION -UPINOCCHIO_WITH_HPP_FCL)
endif()
# twin_kernel sits at the top of site-packages, beside libpinocchio's cmeel.prefix.
set_target_properties(twin_kernel PROPERTIES INSTALL_RPATH "$ORIGIN/cmeel.prefix/lib")
install(TARGETS twin_kernel LIBRARY DESTINATION .)
