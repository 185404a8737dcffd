# hopperflow::sweep — many DEM runs from one sweep file: cases, the content-keyed run cache,
# local and MPI execution, the sweep tables (docs/sweeps.md).
add_library(hopperflow_sweep STATIC
  src/plan.cpp
  src/runner.cpp
  src/tables.cpp
  src/mpi.cpp
  src/speed_error.cpp)
add_library(hopperflow::sweep ALIAS hopperflow_sweep)
target_include_directories(hopperflow_sweep PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(hopperflow_sweep PUBLIC hopperflow::core hopperflow::sim PRIVATE GSL::gsl fmt::fmt)
# MPI only when found (the cases are dispatched over ranks; plain use never initialises it).
if(MPI_C_FOUND)
  target_link_libraries(hopperflow_sweep PRIVATE MPI::MPI_C)
  target_compile_definitions(hopperflow_sweep PRIVATE HOPPER_HAVE_MPI=1)
endif()
