raf_test(test_clock_logic SOURCES test_clock_logic.cpp test_clock_protocol.cpp
         test_clock_display.cpp test_clock_journal.cpp
         LIBS raf_clock raf_clock_journal raf_common LABELS unit)
raf_test(test_clock_integration SOURCES test_clock_integration.cpp
         LIBS raf_net raf_proto raf_common LABELS integration TIMEOUT 120)
add_dependencies(test_clock_integration raf-clock raf-clock-display)
if(TARGET raf-ctl)
  add_dependencies(test_clock_integration raf-ctl)  # the keys of the no-arguments start
endif()

# The service in-process: its sockets on loopback, its time a ManualTime.
raf_test(test_clock_service SOURCES test_clock_service.cpp
         LIBS raf_clock_service raf_proto raf_common LABELS integration TIMEOUT 60)

# With the real referee and raf-ctl, when they are part of this build.
if(TARGET raf-referee AND TARGET raf-ctl)
  raf_test(test_clock_with_referee SOURCES test_clock_with_referee.cpp
           LIBS raf_net raf_proto raf_common LABELS integration TIMEOUT 120)
  add_dependencies(test_clock_with_referee raf-clock raf-clock-display raf-referee raf-ctl)
endif()

# Floods from hostile peers: the broadcast and the other robots keep their share.
# Alone (SERIAL): the flooders load both cores, and a test beside them took the
# clock below the broadcast rate the test asks for (8.997 Hz against 9).
raf_test(test_clock_flood SOURCES test_clock_flood.cpp
         LIBS raf_net raf_proto raf_common LABELS integration TIMEOUT 120 SERIAL)
add_dependencies(test_clock_flood raf-clock)
