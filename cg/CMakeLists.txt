# hopperflow::cg — coarse-graining (kernel, grid, time averaging), outlet profiles and the
# transition height; shared by sim/ and exp/ so both fields are computed the same way.
add_library(hopperflow_cg STATIC
  src/kernel.cpp
  src/coarse_graining.cpp
  src/fields_io.cpp
  src/profiles.cpp
  src/profile_io.cpp)
add_library(hopperflow::cg ALIAS hopperflow_cg)
target_include_directories(hopperflow_cg PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(hopperflow_cg PUBLIC hopperflow::core PRIVATE GSL::gsl)
