# raf_mechatag: the detector (pure: images in, results out).
add_library(raf_mechatag src/config.cpp src/ellipse.cpp src/pose.cpp src/detector.cpp)
target_include_directories(raf_mechatag PUBLIC include)
target_link_libraries(raf_mechatag PUBLIC raf_common raf_proto opencv_core opencv_imgproc
                                          opencv_calib3d Eigen3::Eigen PRIVATE raf_warnings)
