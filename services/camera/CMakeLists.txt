# raf-camera and raf-calibrate.
# raf_camera: the pure pipeline (detection, PnP, part poses, smoothing,
# calibration maths); it takes images and returns messages, no I/O.
# raf_camera_io: frame sources (files, video, V4L2, GStreamer, Aravis, the
# simulator) and intrinsics files; everything that touches a device or a disk.
add_library(raf_camera
  src/dictionary.cpp
  src/marker_detector.cpp
  src/marker_rescue.cpp
  src/change_detector.cpp
  src/extrinsics.cpp
  src/part_pose.cpp
  src/smoothing.cpp
  src/pipeline.cpp
  src/calibration.cpp
  src/view_selector.cpp
  src/settings.cpp
  src/service.cpp)
target_include_directories(raf_camera PUBLIC include)
target_link_libraries(raf_camera PUBLIC raf_common raf_proto ${OpenCV_LIBS} PRIVATE raf_warnings)
target_include_directories(raf_camera SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# The simulator is optional at build time: the sim:SCENARIO source is compiled
# in when the raf_sim target exists (it is defined after this folder, so the
# test is a generator expression, evaluated once every folder is read).
add_library(raf_camera_io
  src/intrinsics_io.cpp
  src/image_files.cpp
  src/frame_sources.cpp
  src/sim_source.cpp
  src/aravis_source.cpp
  src/libcamera_source.cpp)
target_include_directories(raf_camera_io PUBLIC include)
target_include_directories(raf_camera_io PRIVATE ${RAF_SOURCE_DIR}/services/sim/include)
target_link_libraries(raf_camera_io PUBLIC raf_camera raf_common PRIVATE raf_warnings raf_runtime
                      $<TARGET_NAME_IF_EXISTS:raf_sim>)
target_compile_definitions(raf_camera_io PRIVATE $<$<TARGET_EXISTS:raf_sim>:RAF_HAVE_SIM=1>)
if(ARAVIS_FOUND)
  target_link_libraries(raf_camera_io PRIVATE PkgConfig::ARAVIS)
  target_compile_definitions(raf_camera_io PRIVATE RAF_HAVE_ARAVIS=1)
endif()

# libcamera (the Raspberry Pi's camera stack; Debian 12 has 0.0.3): the
# native libcamera: source, when pkg-config finds it.
option(RAF_WITH_LIBCAMERA "Build the libcamera: source when libcamera is found" ON)
if(RAF_WITH_LIBCAMERA)
  pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
endif()
if(LIBCAMERA_FOUND)
  target_link_libraries(raf_camera_io PRIVATE PkgConfig::LIBCAMERA)
  target_compile_definitions(raf_camera_io PRIVATE RAF_HAVE_LIBCAMERA=1)
  message(STATUS "raf-camera: libcamera ${LIBCAMERA_VERSION} source")
endif()

add_executable(raf-camera src/camera_main.cpp)
target_link_libraries(raf-camera PRIVATE raf_camera_io raf_camera raf_proto raf_runtime raf_net
                      raf_warnings)

add_executable(raf-calibrate src/calibrate_main.cpp)
target_link_libraries(raf-calibrate PRIVATE raf_camera_io raf_camera raf_runtime raf_warnings)
# --report runs the report tool; installed beside it, or the source tree's.
target_compile_definitions(raf-calibrate PRIVATE
                           RAF_REPORT_SOURCE="${RAF_SOURCE_DIR}/services/report/raf-report")

install(TARGETS raf-camera raf-calibrate)
