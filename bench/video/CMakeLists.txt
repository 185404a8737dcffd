# Benchmarks of exp/video: frames/s of detection and linking on rendered 1280x800 frames.
add_executable(bench_video video_bench.cpp)
target_link_libraries(bench_video PRIVATE hopperflow::exp_video benchmark::benchmark OpenMP::OpenMP_CXX)
