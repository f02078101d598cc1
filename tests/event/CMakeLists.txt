# A whole event: three teams over three rounds through the real referee
# service (in-process, inproc:// sockets, a ManualTime), the clock's own
# state machine drawing each run, then the standings and the re-scoring.
raf_test(test_event_rehearsal SOURCES test_event_rehearsal.cpp
         LIBS raf_referee_service raf_clock LABELS unit)
target_include_directories(test_event_rehearsal PRIVATE ${RAF_SOURCE_DIR}/tests/referee)
add_dependencies(test_event_rehearsal raf-referee)
