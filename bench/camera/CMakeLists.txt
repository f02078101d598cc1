# bench_camera: the full raf-camera pipeline against plain
# cv::aruco::detectMarkers (default parameters) on the same simulated frames.
add_executable(bench_camera bench_camera.cpp)
target_link_libraries(bench_camera PRIVATE raf_camera raf_sim raf_runtime CLI11::CLI11 raf_warnings)
target_compile_definitions(bench_camera PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
# The targets in ctest, as ratios measured in the same run: static, a moving
# robot at 2, 10 and 30 fps and stills at both resolutions, short windows
# (about 1-2 minutes on a loaded 2-core machine).
add_test(NAME bench_camera_check COMMAND bench_camera --check)
# bench_rescue: the hard set's found rates and false ids (plain detectMarkers,
# full search without and with the rescue) and the rescue's cost on normal frames.
add_executable(bench_rescue bench_rescue.cpp)
target_link_libraries(bench_rescue PRIVATE raf_camera raf_sim raf_runtime CLI11::CLI11 raf_warnings)
target_include_directories(bench_rescue PRIVATE ${RAF_SOURCE_DIR}/tests/camera)
target_compile_definitions(bench_rescue PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
# Alone: its ratios are measured in one process, but another test on the
# second core would slow the background full search it relies on.
set_tests_properties(bench_camera_check PROPERTIES LABELS bench TIMEOUT 900 RUN_SERIAL ON)
