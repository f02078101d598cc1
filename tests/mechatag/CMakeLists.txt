raf_test(test_mechatag_plate SOURCES test_plate.cpp LIBS raf_sim_plate LABELS unit TIMEOUT 120)
raf_test(test_mechatag_detector SOURCES test_detector.cpp LIBS raf_mechatag raf_sim_plate
         LABELS unit TIMEOUT 180)
raf_test(test_mechatag_service SOURCES test_service.cpp
         LIBS raf_mechatag_service raf_mechatag_client LABELS integration TIMEOUT 180)
raf_test(test_mechatag_codec SOURCES test_codec.cpp LIBS raf_mechatag LABELS unit TIMEOUT 60)
raf_test(test_mechatag_shutdown SOURCES test_shutdown.cpp LIBS raf_mechatag_client
         LABELS integration TIMEOUT 120)
add_dependencies(test_mechatag_shutdown raf-mechatag)
# arv-fake-gv-camera answers on the fixed GVCP port 3956: one such test at a time.
raf_test(test_mechatag_aravis SOURCES test_aravis.cpp
         LIBS raf_mechatag_service raf_mechatag_client LABELS integration TIMEOUT 180
         LOCK gige_fake_camera)
raf_test(test_mechatag_flood SOURCES test_flood.cpp LIBS raf_mechatag_client
         LABELS integration TIMEOUT 120)
add_dependencies(test_mechatag_flood raf-mechatag)
