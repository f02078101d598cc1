# raf_referee: the rules engine (pure: no sockets, no files, no clock reads).
add_library(raf_referee src/engine.cpp src/json.cpp src/replay.cpp src/standings.cpp
                        src/stamp_mapper.cpp src/camera_clocks.cpp src/config.cpp src/fusion.cpp
                        src/tracker.cpp)
target_include_directories(raf_referee PUBLIC include)
target_link_libraries(raf_referee PUBLIC raf_common raf_proto PRIVATE raf_warnings)

# raf_referee_journal: the SQLite journal (the one piece of I/O the rules need).
add_library(raf_referee_journal src/journal.cpp src/history.cpp)
target_include_directories(raf_referee_journal PUBLIC include)
target_link_libraries(raf_referee_journal PUBLIC raf_referee raf_sqlite Threads::Threads PRIVATE raf_warnings)

# raf_referee_service: the service as a library (the main runs it, tests drive it in-process).
add_library(raf_referee_service src/service.cpp src/fusion_link.cpp)
target_include_directories(raf_referee_service PUBLIC include)
target_link_libraries(raf_referee_service PUBLIC raf_referee raf_referee_journal raf_net raf_runtime
                                          PRIVATE raf_warnings)

add_executable(raf-referee src/main.cpp)
target_link_libraries(raf-referee PRIVATE raf_referee_service raf_warnings)
install(TARGETS raf-referee)
