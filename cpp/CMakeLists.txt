# Core library: no pybind11 anywhere below src/ and include/.
add_library(mcdem_core STATIC
  src/neighbor.cpp
  src/simulation.cpp
  src/force_stages.cpp
  src/particle_order.cpp
  src/multicontact.cpp
  src/restitution.cpp
  src/observables.cpp
  src/energy.cpp
  src/checkpoint.cpp)
target_include_directories(mcdem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mcdem_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_options(mcdem_core PRIVATE -Wall -Wextra -Wno-unknown-pragmas -fno-math-errno)
if(MCDEM_WERROR)
  target_compile_options(mcdem_core PRIVATE -Werror)
endif()
if(MCDEM_NATIVE)
  target_compile_options(mcdem_core PUBLIC -march=native)
endif()
if(MCDEM_SANITIZE)
  target_compile_options(mcdem_core PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(mcdem_core PUBLIC -fsanitize=address,undefined)
endif()

if(MCDEM_PYTHON AND Python_Development.Module_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG QUIET)
  if(NOT pybind11_FOUND)
    execute_process(COMMAND "${Python_EXECUTABLE}" -m pybind11 --cmakedir
                    OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    find_package(pybind11 CONFIG)
  endif()
  if(pybind11_FOUND)
    pybind11_add_module(_core bindings/module.cpp)
    target_link_libraries(_core PRIVATE mcdem_core)
    install(TARGETS _core DESTINATION mcdem)
  endif()
endif()

if(BUILD_TESTING)
  enable_testing()
  add_subdirectory(tests)
endif()
