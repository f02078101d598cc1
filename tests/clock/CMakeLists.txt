raf_test(test_clock_logic SOURCES test_clock_logic.cpp test_clock_protocol.cpp
         test_clock_display.cpp test_clock_journal.cpp
         LIBS raf_clock raf_clock_journal raf_common LABELS unit)
