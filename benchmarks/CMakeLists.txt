find_package(benchmark REQUIRED)
add_executable(bstune_benchmarks simulator_benchmark.cc identify_benchmark.cc tune_benchmark.cc)
target_link_libraries(bstune_benchmarks PRIVATE bstune benchmark::benchmark)
target_compile_options(bstune_benchmarks PRIVATE ${BSTUNE_WARNINGS})
target_compile_definitions(bstune_benchmarks PRIVATE BSTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The Team's collective calls over MPI ranks (run under mpirun; docs/performance.md).
add_executable(bstune_mpi_benchmarks mpi_benchmark.cc)
target_link_libraries(bstune_mpi_benchmarks PRIVATE bstune benchmark::benchmark)
target_compile_options(bstune_mpi_benchmarks PRIVATE ${BSTUNE_WARNINGS})
