# hopperflow::exp_video — video: preprocess -> locate -> link -> analyse (fields, flow rate),
# the frame source (video files, image sequences) and the synthetic renderer with truth.
hopper_add_library(exp_video SOURCES
  src/synthetic.cpp
  src/locate.cpp
  src/fast_filters.cpp
  src/link.cpp
  src/analyse.cpp
  src/outlet_profile.cpp
  src/frame_source.cpp
  src/track_io.cpp
  src/tracking.cpp
  src/trajectory_source.cpp
  src/bead_model.cpp
  src/populations.cpp)
target_include_directories(hopperflow_exp_video PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(hopperflow_exp_video PUBLIC hopperflow::core hopperflow::cg ${OpenCV_LIBS} PRIVATE OpenMP::OpenMP_CXX TIFF::TIFF)
