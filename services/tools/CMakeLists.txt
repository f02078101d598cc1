add_executable(raf-check check_main.cpp)
target_link_libraries(raf-check PRIVATE raf_proto raf_common raf_runtime raf_warnings)
# The cameras' clocks as the referee maps them, when the referee is built.
if(TARGET raf_referee)
  target_link_libraries(raf-check PRIVATE raf_referee)
  target_compile_definitions(raf-check PRIVATE RAF_CHECK_CAMERA_CLOCKS=1)
endif()
install(TARGETS raf-check)

add_executable(raf-tap tap_main.cpp)
target_link_libraries(raf-tap PRIVATE raf_proto raf_net raf_runtime raf_warnings)
install(TARGETS raf-tap)

add_executable(raf-annotate annotate_main.cpp)
target_link_libraries(raf-annotate PRIVATE raf_proto raf_common raf_runtime ${OpenCV_LIBS} raf_warnings)
install(TARGETS raf-annotate)
