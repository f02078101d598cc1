# Keys, authentication and signed datagrams (issue 15's findings 1 and 4).
raf_test(test_auth_keys SOURCES test_auth_keys.cpp LIBS raf_net raf_clock LABELS unit TIMEOUT 60)
if(TARGET raf-referee AND TARGET raf-clock AND TARGET raf-ctl AND TARGET raf-web)
  raf_test(test_auth_live SOURCES test_auth_live.cpp LIBS raf_net raf_proto raf_common
           LABELS integration TIMEOUT 120)
  target_link_libraries(test_auth_live PRIVATE PkgConfig::HTTPLIB)
  add_dependencies(test_auth_live raf-referee raf-clock raf-clock-display raf-ctl raf-web)
endif()
