# hopperflow::cg — coarse-graining (kernel, grid, time averaging), outlet profiles and the
# transition height; shared by sim/ and exp/ so both fields are computed the same way.
hopper_add_library(cg SOURCES
  src/kernel.cpp
  src/coarse_graining.cpp
  src/fields_io.cpp
  src/profiles.cpp
  src/profile_io.cpp)
target_link_libraries(hopperflow_cg PUBLIC hopperflow::core PRIVATE GSL::gsl)
