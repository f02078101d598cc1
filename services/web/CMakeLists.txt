# raf_web: the web view's logic (live view, SSE framing and fan-out, command
# validation, field drawing data). Pure: no sockets, no files.
add_library(raf_web src/web_config.cpp src/sse.cpp src/live_view.cpp src/commands.cpp
                    src/field_view.cpp)
target_include_directories(raf_web PUBLIC include)
target_link_libraries(raf_web PUBLIC raf_common raf_proto PRIVATE raf_warnings)

# raf-web: the gateway (HTTP via Debian's cpp-httplib, which is a compiled
# library there: link it and use its ABI defines from pkg-config).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
add_library(raf_web_gateway src/gateway.cpp src/http_front.cpp)
target_include_directories(raf_web_gateway PUBLIC include)
target_link_libraries(raf_web_gateway PUBLIC raf_web raf_net raf_runtime PkgConfig::HTTPLIB
                                             Threads::Threads PRIVATE raf_warnings)
target_compile_definitions(raf_web_gateway PRIVATE
                           RAF_WEB_SOURCE_WWW="${CMAKE_CURRENT_SOURCE_DIR}/www")

add_executable(raf-web src/main.cpp)
target_link_libraries(raf-web PRIVATE raf_web_gateway raf_warnings)

install(TARGETS raf-web)
install(DIRECTORY www/ DESTINATION share/raf/www)
