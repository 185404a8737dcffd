# hopper_add_library(<part> SOURCES <file>...): one library of the project, as every part is made:
#   - the static library hopperflow_<part> of those sources,
#   - its alias hopperflow::<part>, the name other targets link (and, once installed, the name a
#     consumer's find_package(hopperflow) gives: cmake/HopperInstall.cmake exports it so),
#   - its public headers in <folder>/include, found there in this build and in include/ when
#     installed,
#   - built as a unity build when HOPPER_UNITY_BUILD is on (the default): its sources compiled in
#     batches of 8 per translation unit, so the heavy headers (Eigen, Ceres, nlohmann-json, OpenCV)
#     are parsed and their templates instantiated once per batch instead of once per file — about
#     half the CPU time of the libraries' cold build (docs/performance.md "Build and test time").
#     Names in anonymous namespaces must therefore be unique within a library.
# Dependencies, extra sources (sim/scene.cmake) and compile options are added by the caller, e.g.
#   hopper_add_library(cg SOURCES src/kernel.cpp src/coarse_graining.cpp)
#   target_link_libraries(hopperflow_cg PUBLIC hopperflow::core PRIVATE GSL::gsl)
function(hopper_add_library part)
  cmake_parse_arguments(PARSE_ARGV 1 ARG "" "" "SOURCES")
  if(ARG_UNPARSED_ARGUMENTS OR NOT ARG_SOURCES)
    message(FATAL_ERROR "hopper_add_library(${part}): expected SOURCES <file>..., got '${ARGN}'")
  endif()
  add_library(hopperflow_${part} STATIC ${ARG_SOURCES})
  add_library(hopperflow::${part} ALIAS hopperflow_${part})
  target_include_directories(hopperflow_${part}
    PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
  if(HOPPER_UNITY_BUILD)
    set_target_properties(hopperflow_${part} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  endif()
endfunction()
