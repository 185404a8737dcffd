# Benchmarks of sim (Google Benchmark). The scene layer's first; the engine's may follow below.
add_executable(scene_bench scene_bench.cpp)
target_link_libraries(scene_bench PRIVATE hopperflow::sim benchmark::benchmark fmt::fmt)
# The engine's throughput benchmark (particle-steps/s); docs/model.md quotes it.
add_executable(engine_bench engine_bench.cpp)
target_link_libraries(engine_bench PRIVATE hopperflow::sim benchmark::benchmark)
# Costs of the 512-bit instructions behind the AVX-512 pair kernel (docs/performance.md).
add_executable(vector_costs_bench vector_costs_bench.cpp)
target_link_libraries(vector_costs_bench PRIVATE benchmark::benchmark)
if(HOPPER_SIM_MARCH)
  target_compile_options(vector_costs_bench PRIVATE -march=${HOPPER_SIM_MARCH})
endif()
