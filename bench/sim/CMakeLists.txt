add_executable(bench_sim bench_sim.cpp)
target_link_libraries(bench_sim PRIVATE raf_sim raf_warnings)
target_compile_definitions(bench_sim PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
