# The web view: its pure logic, the gateway as a process on loopback, and the
# pages end to end in headless Chromium (Playwright).
raf_test(test_web_logic SOURCES test_web_logic.cpp LIBS raf_web LABELS "web;unit" TIMEOUT 60)

raf_test(test_web_gateway SOURCES test_web_gateway.cpp
         LIBS raf_net raf_proto PkgConfig::HTTPLIB Threads::Threads
         LABELS "web;integration" TIMEOUT 120)
target_compile_definitions(test_web_gateway PRIVATE RAF_WEB_EXE="$<TARGET_FILE:raf-web>")
add_dependencies(test_web_gateway raf-web)

# raf-web-test-camera: scripted detections (the camera's part) for the e2e test.
add_executable(raf-web-test-camera camera_feed_main.cpp)
target_link_libraries(raf-web-test-camera PRIVATE raf_net raf_proto raf_runtime raf_warnings)

# The pages end to end in headless Chromium, with the real clock and referee.
# playwright-core is installed from the lock file into the build folder
# (npm ci, on first run); the browser is Debian's /usr/bin/chromium, never a
# download. Exit 77 (skipped) only when Chromium cannot start at all.
find_program(RAF_NODE node)
if(RAF_NODE AND TARGET raf-referee AND TARGET raf-clock)
  set(node_dir ${CMAKE_CURRENT_BINARY_DIR}/node)
  configure_file(package.json ${node_dir}/package.json COPYONLY)
  configure_file(package-lock.json ${node_dir}/package-lock.json COPYONLY)
  add_test(NAME web_e2e
           COMMAND ${RAF_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e.mjs
                   --web $<TARGET_FILE:raf-web> --referee $<TARGET_FILE:raf-referee>
                   --clock $<TARGET_FILE:raf-clock> --camera $<TARGET_FILE:raf-web-test-camera>
                   --source ${RAF_SOURCE_DIR} --node-dir ${node_dir}
                   --out ${CMAKE_BINARY_DIR}/artefacts/web-e2e)
  # Runs alone: it starts the real clock and referee, and a browser, on a loaded machine.
  set_tests_properties(web_e2e PROPERTIES LABELS "web;e2e" TIMEOUT 180 SKIP_RETURN_CODE 77
                                          RUN_SERIAL TRUE)
else()
  message(STATUS "web_e2e not registered: needs node, raf-referee and raf-clock")
endif()
