# Benchmarks of exp/loadcell: parsing and flow-rate analysis of logs up to 10^6 samples.
add_executable(bench_loadcell loadcell_bench.cpp)
target_link_libraries(bench_loadcell PRIVATE hopperflow::exp_loadcell benchmark::benchmark)
