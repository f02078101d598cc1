raf_test(test_camera_calibration SOURCES test_calibration.cpp LIBS raf_camera_io raf_camera
         LABELS unit TIMEOUT 120)
raf_test(test_camera_pipeline SOURCES test_pipeline.cpp test_smoothing.cpp LIBS raf_camera_io
         raf_camera LABELS unit TIMEOUT 120)
add_dependencies(test_camera_calibration raf-calibrate)
raf_test(test_camera_sim_accuracy SOURCES test_sim_accuracy.cpp LIBS raf_camera raf_sim raf_runtime
         LABELS accuracy TIMEOUT 300)
# arv-fake-gv-camera answers on the fixed GVCP port 3956: one test at a time.
raf_test(test_camera_aravis SOURCES test_aravis.cpp LIBS raf_camera_io raf_camera raf_proto raf_net
         LABELS integration TIMEOUT 120 LOCK gige_fake_camera)
add_dependencies(test_camera_aravis raf-camera)
raf_test(test_camera_service SOURCES test_camera_service.cpp LIBS raf_camera_io raf_camera
         LABELS unit TIMEOUT 60)
raf_test(test_camera_sources SOURCES test_sources.cpp LIBS raf_camera_io raf_camera raf_runtime LABELS unit
         TIMEOUT 60)
raf_test(test_camera_cli SOURCES test_camera_cli.cpp LIBS raf_camera_io raf_camera raf_proto raf_net
         LABELS integration TIMEOUT 180)
add_dependencies(test_camera_cli raf-camera)
raf_test(test_camera_marker_rescue SOURCES test_marker_rescue.cpp LIBS raf_camera raf_sim
         raf_runtime LABELS unit TIMEOUT 180)
raf_test(test_camera_rescue_accuracy SOURCES test_rescue_accuracy.cpp LIBS raf_camera raf_sim
         raf_runtime LABELS accuracy TIMEOUT 600)
# A recorded round-3 match at 2 fps (raf-sim frames) through raf-camera's
# images source and raf-referee --replay (rendering 320 frames dominates:
# minutes on an idle machine, 15 on a 2-core one loaded 8 times over).
raf_test(test_camera_replay SOURCES test_camera_replay.cpp LIBS raf_camera_io raf_camera
         LABELS integration TIMEOUT 3600)
add_dependencies(test_camera_replay raf-camera raf-sim raf-referee)
