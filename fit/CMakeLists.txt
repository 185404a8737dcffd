# hopperflow::fit — flow laws, Ceres fits with uncertainties, GSL cross-check, calibration loop (tables are read with core/csv_read.hpp).
hopper_add_library(fit SOURCES
  src/laws.cpp
  src/fit_law.cpp
  src/fit_report.cpp
  src/gsl_fit.cpp
  src/calibration.cpp
  src/calibration_surrogate.cpp
  src/calibration_posterior.cpp
  src/calibration_io.cpp
  src/calibration_target.cpp)
target_link_libraries(hopperflow_fit PUBLIC hopperflow::core Ceres::ceres GSL::gsl Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
