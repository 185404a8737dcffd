# Benchmarks (Google Benchmark); never run by the tests. docs/performance.md says how to run them.
add_subdirectory(sim)
add_subdirectory(loadcell)
add_subdirectory(video)
