# Benchmarks of sim
