# Installs the libraries, their public headers and a CMake package, so a lab's own code can use
#   find_package(hopperflow REQUIRED)
#   target_link_libraries(my_analysis PRIVATE hopperflow::sim hopperflow::sweep hopperflow::exp hopperflow::fit)
# tests/package/ builds such a consumer against an installed tree (ctest package_consumer_test).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(HOPPER_LIBRARY_TARGETS
  hopperflow_core hopperflow_cg hopperflow_sim hopperflow_sweep hopperflow_exp_loadcell hopperflow_exp_video hopperflow_exp
  hopperflow_fit)
set(HOPPER_LIBRARY_HEADER_DIRS
  core/include cg/include sim/include sweep/include exp/loadcell/include exp/video/include fit/include)
# hopperflowConfig.cmake finds MPI when the sweep library was built with it (it links MPI::MPI_C).
set(HOPPER_PACKAGE_NEEDS_MPI ${MPI_C_FOUND})
foreach(t ${HOPPER_LIBRARY_TARGETS})
  string(REPLACE "hopperflow_" "" export_name ${t})  # hopperflow::sim, as inside this build
  set_target_properties(${t} PROPERTIES EXPORT_NAME ${export_name})
endforeach()
install(TARGETS ${HOPPER_LIBRARY_TARGETS} EXPORT hopperflowTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
foreach(d ${HOPPER_LIBRARY_HEADER_DIRS})
  install(DIRECTORY ${CMAKE_SOURCE_DIR}/${d}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
set(HOPPER_PACKAGE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/hopperflow)
install(EXPORT hopperflowTargets NAMESPACE hopperflow:: DESTINATION ${HOPPER_PACKAGE_DIR})
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/hopperflowConfig.cmake.in
  ${CMAKE_BINARY_DIR}/hopperflowConfig.cmake INSTALL_DESTINATION ${HOPPER_PACKAGE_DIR})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/hopperflowConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/hopperflowConfig.cmake ${CMAKE_BINARY_DIR}/hopperflowConfigVersion.cmake
  DESTINATION ${HOPPER_PACKAGE_DIR})
