raf_test(test_proto SOURCES test_codec.cpp LIBS raf_proto LABELS unit)
