raf_test(test_referee_engine SOURCES test_engine.cpp LIBS raf_referee raf_runtime LABELS unit)
raf_test(test_referee_journal SOURCES test_journal.cpp LIBS raf_referee_journal raf_runtime SQLite::SQLite3 LABELS unit)
