# hopperflow::sim — the 2D DEM solver for the quasi-2D hopper.
# The engine (particles, contact law, walls, neighbour search, integrator) is listed here;
# the hopper scene layer (scene files, filling, re-injection, observers, outputs) in scene.cmake.
add_library(hopperflow_sim STATIC
  src/material.cpp
  src/model_registry.cpp
  src/particles.cpp
  src/solver.cpp)
add_library(hopperflow::sim ALIAS hopperflow_sim)
target_include_directories(hopperflow_sim PUBLIC include)
target_link_libraries(hopperflow_sim PUBLIC hopperflow::core hopperflow::cg OpenMP::OpenMP_CXX fmt::fmt GSL::gsl)
# sqrt without errno handling compiles to one instruction in the contact loop.
target_compile_options(hopperflow_sim PRIVATE -fno-math-errno)
include(${CMAKE_CURRENT_SOURCE_DIR}/scene.cmake OPTIONAL)
