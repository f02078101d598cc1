# raf-report: the papers' figures and tables from what the services record.
# The figures are drawn by raf-report (Python and matplotlib) from JSON;
# raf-report-smooth replays recorded raw part positions through the camera's
# own smoothers (C++, where PartSmoother lives), so that one recording gives
# the raw, IIR and Kalman columns of the accuracy report.
install(PROGRAMS raf-report TYPE BIN)
if(NOT TARGET raf_camera)  # RAF_ONLY without camera: the script alone
  return()
endif()
add_executable(raf-report-smooth src/smooth_main.cpp)
target_link_libraries(raf-report-smooth PRIVATE raf_camera raf_proto raf_common raf_runtime raf_warnings)
install(TARGETS raf-report-smooth)
