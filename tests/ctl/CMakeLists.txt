raf_test(test_command_server SOURCES test_command_server.cpp LIBS raf_net LABELS integration TIMEOUT 60)
