# raf_clock: the clock's logic (state machine, draw, robot protocol, display
# state and rendering, recovery); pure, no sockets or files.
add_library(raf_clock src/config.cpp src/clock.cpp src/robot_protocol.cpp src/display_state.cpp
                      src/recovery.cpp src/display.cpp)
target_include_directories(raf_clock PUBLIC include)
target_link_libraries(raf_clock PUBLIC raf_common raf_proto raf_signing PRIVATE raf_warnings)

# raf_clock_journal: the SQLite journal.
add_library(raf_clock_journal src/journal.cpp)
target_include_directories(raf_clock_journal PUBLIC include)
target_link_libraries(raf_clock_journal PUBLIC raf_clock raf_sqlite PRIVATE raf_warnings)

# raf_clock_service: the service itself (sockets, journal, display
# broadcast), a library so that tests can drive it in-process.
add_library(raf_clock_service src/service.cpp)
target_include_directories(raf_clock_service PUBLIC include)
target_link_libraries(raf_clock_service PUBLIC raf_clock raf_clock_journal raf_net raf_runtime
                                        PRIVATE raf_warnings)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/src/clock_main.cpp)
  add_executable(raf-clock src/clock_main.cpp)
  target_link_libraries(raf-clock PRIVATE raf_clock_service raf_warnings)
  install(TARGETS raf-clock)
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/src/display_main.cpp)
  add_executable(raf-clock-display src/display_main.cpp)
  target_link_libraries(raf-clock-display PRIVATE raf_clock raf_net raf_runtime raf_warnings)
  install(TARGETS raf-clock-display)
endif()
