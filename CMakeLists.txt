cmake_minimum_required(VERSION 3.18)
if(DEFINED SKBUILD_PROJECT_NAME)
  project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)
else()
  project(mcdem VERSION 0.1.0 LANGUAGES CXX)  # standalone build (ctest)
endif()

option(BUILD_TESTING "Build the C++ unit tests (ctest)" ON)
option(MCDEM_PYTHON "Build the pybind11 module mcdem._core" ON)
option(MCDEM_SANITIZE "Build with address + undefined-behaviour sanitizers" OFF)
option(MCDEM_WERROR "Treat compiler warnings as errors" OFF)
option(MCDEM_NATIVE "Tune for the build machine (-march=native); off for portable wheels" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# Eigen 3.4 from a package: PyPI cmeel-eigen (found through the running Python) or the
# system's libeigen3-dev. Never vendored.
find_package(Python COMPONENTS Interpreter Development.Module)
if(Python_Interpreter_FOUND)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c "import cmeel, os; print(os.path.join(os.path.dirname(os.path.dirname(cmeel.__file__)), 'cmeel.prefix'))"
    OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(_cmeel_prefix AND EXISTS "${_cmeel_prefix}")
    list(APPEND CMAKE_PREFIX_PATH "${_cmeel_prefix}")
  endif()
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# enable_testing() must be called in the top-level directory, or `ctest` run in the build
# root finds no tests (it only reads the root CTestTestfile.cmake).
if(BUILD_TESTING)
  enable_testing()
endif()
add_subdirectory(cpp)
