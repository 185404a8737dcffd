# hopperflow::sweep — many DEM runs from one sweep file: cases, the content-keyed run cache,
# local and MPI execution, the sweep tables (docs/sweeps.md).
hopper_add_library(sweep SOURCES
  src/plan.cpp
  src/runner.cpp
  src/tables.cpp
  src/mpi.cpp
  src/speed_error.cpp)
target_link_libraries(hopperflow_sweep PUBLIC hopperflow::core hopperflow::sim PRIVATE GSL::gsl fmt::fmt)
# MPI only when found (the cases are dispatched over ranks; plain use never initialises it).
if(MPI_C_FOUND)
  target_link_libraries(hopperflow_sweep PRIVATE MPI::MPI_C)
  target_compile_definitions(hopperflow_sweep PRIVATE HOPPER_HAVE_MPI=1)
endif()
