# The independent development sample's loader, noise model and scoring
# (shared/data/mechatag-dev beside the checkout), for the bench and the tests.
add_library(raf_mechatag_devsample STATIC dev_sample.cpp)
target_include_directories(raf_mechatag_devsample PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(raf_mechatag_devsample PUBLIC raf_mechatag opencv_imgcodecs PRIVATE raf_warnings)
target_compile_definitions(raf_mechatag_devsample PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")

# bench_mechatag: the paper's Table 3 on simulator plates, ours vs OpenCV,
# and the development sample.
add_executable(bench_mechatag bench_mechatag.cpp)
target_link_libraries(bench_mechatag PRIVATE raf_mechatag raf_mechatag_devsample raf_sim_plate
                                             opencv_features2d CLI11::CLI11 raf_warnings)
target_compile_definitions(bench_mechatag PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
add_test(NAME bench_mechatag_quick COMMAND bench_mechatag --quick)
set_tests_properties(bench_mechatag_quick PROPERTIES LABELS bench TIMEOUT 300)

add_executable(mechatag_quick_probe quick_probe.cpp)
target_link_libraries(mechatag_quick_probe PRIVATE raf_mechatag raf_sim_plate opencv_imgcodecs)
