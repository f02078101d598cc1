# raf_common: configuration model (field, parts), JSON file reading, Result.
# Pure: no sockets. raf_runtime: flags, logging, signals, time.
add_library(raf_common src/json_file.cpp src/text_file.cpp src/field.cpp src/rules.cpp src/teams.cpp
                       src/time_source.cpp src/intrinsics.cpp src/camera_profiles.cpp)
target_include_directories(raf_common PUBLIC include)
target_link_libraries(raf_common PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE raf_warnings)

# raf_sqlite: the journals' SQLite layer.
add_library(raf_sqlite src/sqlite.cpp)
target_include_directories(raf_sqlite PUBLIC include)
target_link_libraries(raf_sqlite PUBLIC SQLite::SQLite3 PRIVATE raf_warnings)

add_library(raf_runtime src/runtime.cpp)
target_include_directories(raf_runtime PUBLIC include)
target_link_libraries(raf_runtime PUBLIC raf_common spdlog::spdlog CLI11::CLI11 PRIVATE raf_warnings)
target_compile_definitions(raf_runtime PRIVATE RAF_VERSION="${PROJECT_VERSION}"
                                               RAF_SOURCE_CONFIG_DIR="${RAF_SOURCE_DIR}/config")
if(TARGET PkgConfig::SYSTEMD)
  target_link_libraries(raf_runtime PRIVATE PkgConfig::SYSTEMD)
  target_compile_definitions(raf_runtime PRIVATE RAF_HAVE_SYSTEMD=1)
endif()

# raf_net: the ZeroMQ and UDP helpers every service's main uses, the keys
# (auth) and the datagram signatures (libsodium, which libzmq uses too).
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
add_library(raf_signing src/signing.cpp)
target_include_directories(raf_signing PUBLIC include)
target_link_libraries(raf_signing PUBLIC raf_common PRIVATE PkgConfig::SODIUM raf_warnings)
add_library(raf_net src/zmq_util.cpp src/udp.cpp src/command_server.cpp src/auth.cpp)
target_include_directories(raf_net PUBLIC include)
target_link_libraries(raf_net PUBLIC PkgConfig::ZMQ raf_common raf_proto raf_signing
                      Threads::Threads PRIVATE spdlog::spdlog raf_warnings)
