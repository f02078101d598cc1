raf_test(test_config SOURCES test_field.cpp test_config_files.cpp LIBS raf_common raf_runtime LABELS unit)
