# hopperflow::sim — the 2D DEM solver for the quasi-2D hopper.
# The engine (particles, contact law, walls, neighbour search, integrator) is listed here;
# the hopper scene layer (scene files, filling, re-injection, observers, outputs) in scene.cmake.
hopper_add_library(sim SOURCES
  src/material.cpp
  src/model_registry.cpp
  src/particles.cpp
  src/solver.cpp)
target_link_libraries(hopperflow_sim PUBLIC hopperflow::core hopperflow::cg OpenMP::OpenMP_CXX fmt::fmt GSL::gsl)
# sqrt without errno handling compiles to one instruction, and without trapping math the branch-free
# contact kernels (selects around divisions) vectorise. Neither changes any result: no code here
# reads errno or floating-point exception flags.
target_compile_options(hopperflow_sim PRIVATE -fno-math-errno -fno-trapping-math)
# clang: no fused multiply-add contraction. Its default contracts a*b+c within one expression,
# i.e. in the plain pair pass but not across the SIMD pass's separate batch operations, and the
# two passes then differ in the last bits (tests/sim/pair_kernel_test.cpp failed by 1.3e-12
# relative). GCC's default contracts both passes alike and is left as it is.
target_compile_options(hopperflow_sim PRIVATE $<$<CXX_COMPILER_ID:Clang>:-ffp-contract=off>)
# Instruction set of the engine. The default, "native", uses what the building machine has
# (AVX2/AVX-512 on the development machines: about 1.5x the throughput of plain x86-64, see
# docs/performance.md); scripts/demo and scripts/test build and run on the same machine. For a
# binary that must run elsewhere configure with -DHOPPER_SIM_MARCH= (empty: compiler default) or
# a named level such as x86-64-v3.
set(HOPPER_SIM_MARCH "native" CACHE STRING "-march= value for the DEM engine (empty: compiler default)")
if(HOPPER_SIM_MARCH)
  target_compile_options(hopperflow_sim PRIVATE -march=${HOPPER_SIM_MARCH})
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/scene.cmake)  # the scene layer: required, never silently dropped
