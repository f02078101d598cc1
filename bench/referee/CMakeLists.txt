# bench_referee: N cameras x fps of simulated detections at real time into one
# raf-referee process over loopback ZeroMQ; frame-to-publication latency,
# late or dropped frames, the referee's CPU.
add_executable(bench_referee bench_referee.cpp)
target_link_libraries(bench_referee PRIVATE raf_referee raf_net raf_runtime CLI11::CLI11
                                            raf_warnings)
target_include_directories(bench_referee PRIVATE ${RAF_SOURCE_DIR}/tests/referee)
target_compile_definitions(bench_referee PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}"
                                                 RAF_BINARY_DIR="${CMAKE_BINARY_DIR}")
add_dependencies(bench_referee raf-referee)
# Briefly, 4 cameras x 30 fps: no frame dropped (latency is reported, not
# asserted here: another engineer's build on the second core moves it).
add_test(NAME bench_referee_check COMMAND bench_referee --cameras 4 --fps 30 --seconds 4
                                          --assert-no-drops)
set_tests_properties(bench_referee_check PROPERTIES LABELS bench TIMEOUT 120 RUN_SERIAL ON)
# fusion_replay: a two-camera demo folder's detections through the fusion,
# offline, against the simulator's truth (README, "Several cameras").
add_executable(fusion_replay fusion_replay.cpp)
target_link_libraries(fusion_replay PRIVATE raf_referee raf_sim CLI11::CLI11 raf_warnings)
