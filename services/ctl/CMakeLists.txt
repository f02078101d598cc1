# raf-ctl: operator commands to the referee's and the clock's command sockets.
add_executable(raf-ctl src/main.cpp)
target_link_libraries(raf-ctl PRIVATE raf_net raf_proto raf_runtime raf_warnings)
install(TARGETS raf-ctl)
