# The hopper scene layer of hopperflow::sim: scene files, filling, re-injection, flow counting,
# clogging, H5MD trajectories and results (sim/include/sim/scene/, sim/src/scene/).
target_sources(hopperflow_sim PRIVATE
  src/scene/scene.cpp
  src/scene/scene_toml.cpp
  src/scene/flow_stats.cpp
  src/scene/h5md_writer.cpp
  src/scene/filling.cpp
  src/scene/observers.cpp
  src/scene/fields.cpp
  src/scene/run.cpp
  src/scene/checkpoint.cpp)
target_link_libraries(hopperflow_sim PRIVATE GSL::gsl)
