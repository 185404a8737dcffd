# Benchmarks of video
