# The web view: its pure logic, the gateway as a process on loopback, and the
# pages end to end in headless Chromium (Playwright).
raf_test(test_web_logic SOURCES test_web_logic.cpp LIBS raf_web LABELS "web;unit" TIMEOUT 60)

raf_test(test_web_gateway SOURCES test_web_gateway.cpp
         LIBS raf_net raf_proto PkgConfig::HTTPLIB Threads::Threads
         LABELS "web;integration" TIMEOUT 120)
target_compile_definitions(test_web_gateway PRIVATE RAF_WEB_EXE="$<TARGET_FILE:raf-web>")
add_dependencies(test_web_gateway raf-web)
