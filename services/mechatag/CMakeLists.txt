# raf_mechatag: the detector (pure: images in, results out).
add_library(raf_mechatag src/config.cpp src/ellipse.cpp src/pose.cpp src/detector.cpp src/faint_rim.cpp
                         src/codec.cpp)
target_include_directories(raf_mechatag PUBLIC include)
target_link_libraries(raf_mechatag PUBLIC raf_common raf_proto opencv_core opencv_imgproc
                                          opencv_imgcodecs opencv_calib3d Eigen3::Eigen
                                   PRIVATE raf_warnings)

# raf_mechatag_service: the server (ROUTER thread + workers) and its cameras.
add_library(raf_mechatag_service src/server.cpp src/grabber.cpp)
target_link_libraries(raf_mechatag_service PUBLIC raf_mechatag raf_net raf_runtime raf_sim_plate
                                                  Threads::Threads PRIVATE raf_warnings)
# Aravis through raf-camera's source when that library is part of the build.
if(TARGET raf_camera_io)
  target_link_libraries(raf_mechatag_service PRIVATE raf_camera_io)
  target_compile_definitions(raf_mechatag_service PRIVATE RAF_MECHATAG_HAVE_CAMERA_IO=1)
endif()

# raf_mechatag_client: for robot controllers.
add_library(raf_mechatag_client src/client.cpp)
target_include_directories(raf_mechatag_client PUBLIC include)
target_link_libraries(raf_mechatag_client PUBLIC raf_proto raf_net raf_runtime PkgConfig::ZMQ
                                          PRIVATE raf_warnings)

add_executable(raf-mechatag src/main.cpp)
target_link_libraries(raf-mechatag PRIVATE raf_mechatag_service raf_warnings)
add_executable(raf-mechatag-client src/client_main.cpp)
target_link_libraries(raf-mechatag-client PRIVATE raf_mechatag_client raf_mechatag raf_warnings)
install(TARGETS raf-mechatag raf-mechatag-client)
