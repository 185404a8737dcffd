# hopperflow::fit — flow laws, Ceres fits with uncertainties, GSL cross-check, calibration loop (tables are read with core/csv_read.hpp).
add_library(hopperflow_fit STATIC
  src/laws.cpp
  src/fit_law.cpp
  src/fit_report.cpp
  src/gsl_fit.cpp
  src/calibration.cpp
  src/calibration_surrogate.cpp
  src/calibration_posterior.cpp
  src/calibration_io.cpp
  src/calibration_target.cpp)
add_library(hopperflow::fit ALIAS hopperflow_fit)
target_include_directories(hopperflow_fit PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(hopperflow_fit PUBLIC hopperflow::core Ceres::ceres GSL::gsl Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
