raf_test(test_mechatag_plate SOURCES test_plate.cpp LIBS raf_sim_plate LABELS unit TIMEOUT 120)
raf_test(test_mechatag_detector SOURCES test_detector.cpp LIBS raf_mechatag raf_sim_plate
         LABELS unit TIMEOUT 180)
raf_test(test_mechatag_service SOURCES test_service.cpp
         LIBS raf_mechatag_service raf_mechatag_client LABELS integration TIMEOUT 180)
raf_test(test_mechatag_faint_rim SOURCES test_faint_rim.cpp
         LIBS raf_mechatag raf_mechatag_devsample LABELS unit TIMEOUT 60)
# faint_rim.hpp is the detector's own (not its public interface).
target_include_directories(test_mechatag_faint_rim PRIVATE ${RAF_SOURCE_DIR}/services/mechatag/src)
raf_test(test_mechatag_pose SOURCES test_pose.cpp LIBS raf_mechatag LABELS unit TIMEOUT 60)
raf_test(test_mechatag_ellipse SOURCES test_ellipse.cpp LIBS raf_mechatag LABELS unit TIMEOUT 60)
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

# The independent development sample (../shared/data/mechatag-dev beside the
# checkout, as CI lays it out, else the copy in data/mechatag-dev): no wrong
# answer, committed recognition.
raf_test(test_mechatag_dev_sample SOURCES test_dev_sample.cpp
         LIBS raf_mechatag raf_mechatag_devsample LABELS unit TIMEOUT 300)

# The Python client (clients/python) against the running service. Debian's
# interpreter, where python3-zmq is installed (scripts/setup).
find_program(RAF_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(RAF_SYSTEM_PYTHON3)
  add_test(NAME test_mechatag_python_client
           COMMAND ${RAF_SYSTEM_PYTHON3} ${RAF_SOURCE_DIR}/clients/python/test_raf_mechatag_client.py)
  set_tests_properties(test_mechatag_python_client PROPERTIES
    LABELS integration TIMEOUT 300
    ENVIRONMENT "RAF_MECHATAG_BIN=$<TARGET_FILE:raf-mechatag>;RAF_SOURCE_DIR=${RAF_SOURCE_DIR}")
else()
  message(WARNING "no /usr/bin/python3: test_mechatag_python_client is not added")
endif()

# The realism check: the simulator's hard plates against the development sample.
raf_test(test_mechatag_realism SOURCES test_realism.cpp
         LIBS raf_sim_plate raf_mechatag_devsample LABELS unit TIMEOUT 300)

# Our POV-Ray renders (services/sim/povray) in the test data path: a committed
# set scored with committed tolerances, and two plates rendered at test time
# (povray, about 8 s of CPU each: label povray, one label, as raf_test takes one).
raf_test(test_mechatag_povray_set SOURCES test_povray_set.cpp
         LIBS raf_mechatag raf_mechatag_devsample LABELS unit TIMEOUT 300)
raf_test(test_mechatag_povray_render SOURCES test_povray_render.cpp
         LIBS raf_mechatag raf_mechatag_devsample LABELS povray TIMEOUT 180)
