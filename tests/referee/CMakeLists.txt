raf_test(test_referee_engine SOURCES test_engine.cpp LIBS raf_referee raf_runtime LABELS unit)
raf_test(test_stamp_mapper SOURCES test_stamp_mapper.cpp LIBS raf_referee LABELS unit)
raf_test(test_referee_journal SOURCES test_journal.cpp LIBS raf_referee_journal raf_runtime SQLite::SQLite3 LABELS unit)
raf_test(test_referee_inprocess SOURCES test_referee_inprocess.cpp LIBS raf_referee_service LABELS unit)
# The real binaries on loopback (they must be built first).
raf_test(test_referee_replay SOURCES test_referee_replay.cpp LIBS raf_proto LABELS integration TIMEOUT 120)
raf_test(test_referee_live SOURCES test_referee_live.cpp LIBS raf_referee raf_net raf_runtime LABELS integration TIMEOUT 180)
add_dependencies(test_referee_replay raf-referee raf-check)
add_dependencies(test_referee_live raf-referee raf-ctl)
