# hopperflow::core — errors, logging, TOML configuration, safe outputs, HDF5 helpers, provenance,
# the flow-rate result schema and the blocking standard error shared by sim/ and exp/.
hopper_add_library(core SOURCES
  src/block_error.cpp
  src/config.cpp
  src/csv_read.cpp
  src/flow_result.cpp
  src/h5.cpp
  src/h5md.cpp
  src/hash.cpp
  src/log.cpp
  src/machine.cpp
  src/output.cpp
  src/provenance.cpp)
add_dependencies(hopperflow_core hopper_git_info)
target_include_directories(hopperflow_core PRIVATE ${HOPPER_GENERATED_DIR})
target_include_directories(hopperflow_core SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
target_link_libraries(hopperflow_core PUBLIC ${HDF5_C_LIBRARIES} OpenSSL::Crypto PkgConfig::TOMLPLUSPLUS nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE GSL::gsl)
target_compile_definitions(hopperflow_core PUBLIC ${HDF5_C_DEFINITIONS})
target_compile_definitions(hopperflow_core PRIVATE
  HOPPER_VERSION="${PROJECT_VERSION}"
  HOPPER_EIGEN_VERSION="${Eigen3_VERSION}"
  HOPPER_OPENCV_VERSION="${OpenCV_VERSION}"
  HOPPER_CERES_VERSION="${Ceres_VERSION}"
  HOPPER_GSL_VERSION="${GSL_VERSION}")
