# Benchmarks of sim
# Engine throughput (particle-steps/s); docs/model.md quotes it.
add_executable(engine_bench engine_bench.cpp)
target_link_libraries(engine_bench PRIVATE hopperflow::sim benchmark::benchmark)
