add_executable(raf-check check_main.cpp)
target_link_libraries(raf-check PRIVATE raf_proto raf_common raf_runtime raf_warnings)
install(TARGETS raf-check)
