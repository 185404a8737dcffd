# Benchmarks of loadcell
