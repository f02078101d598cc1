raf_test(test_config SOURCES test_field.cpp test_config_files.cpp test_rules.cpp
         test_camera_profiles.cpp LIBS raf_common raf_runtime LABELS unit)
raf_test(test_config_walk SOURCES test_config_walk.cpp
         LIBS raf_common raf_clock raf_referee raf_web raf_net raf_mechatag raf_mechatag_service raf_camera
         LABELS unit)
