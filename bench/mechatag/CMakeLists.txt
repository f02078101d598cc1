# bench_mechatag: the paper's Table 3 on simulator plates, ours vs OpenCV.
add_executable(bench_mechatag bench_mechatag.cpp)
target_link_libraries(bench_mechatag PRIVATE raf_mechatag raf_sim_plate opencv_features2d
                                             CLI11::CLI11 raf_warnings)
target_compile_definitions(bench_mechatag PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
add_test(NAME bench_mechatag_quick COMMAND bench_mechatag --quick)
set_tests_properties(bench_mechatag_quick PROPERTIES LABELS bench TIMEOUT 300)

add_executable(mechatag_quick_probe quick_probe.cpp)
target_link_libraries(mechatag_quick_probe PRIVATE raf_mechatag raf_sim_plate opencv_imgcodecs)
