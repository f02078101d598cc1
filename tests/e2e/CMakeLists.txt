# End to end: the demo (the whole stack on the simulated round-3 run) and the
# multi-host test in network namespaces. Both need the built services.
add_test(NAME demo_round3
         COMMAND python3 ${RAF_SOURCE_DIR}/scripts/demo.py --speed 4 --out ${CMAKE_BINARY_DIR}/artefacts/demo --overwrite
                 --progress-s 5)
set_tests_properties(demo_round3 PROPERTIES LABELS "e2e" TIMEOUT 600 RUN_SERIAL TRUE
                     ENVIRONMENT "BUILD_DIR=${CMAKE_BINARY_DIR}")
add_test(NAME multihost_round3 COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/multihost.sh ${RAF_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(multihost_round3 PROPERTIES LABELS "e2e" TIMEOUT 600 RUN_SERIAL TRUE SKIP_RETURN_CODE 77)
# The same run seen by two cameras at opposite corners, fused by the one referee.
add_test(NAME demo_round3_two_cameras
         COMMAND python3 ${RAF_SOURCE_DIR}/scripts/demo.py --speed 4 --cameras 2
                 --out ${CMAKE_BINARY_DIR}/artefacts/demo-two-cameras --overwrite --progress-s 5)
set_tests_properties(demo_round3_two_cameras PROPERTIES LABELS "e2e" TIMEOUT 900 RUN_SERIAL TRUE
                     ENVIRONMENT "BUILD_DIR=${CMAKE_BINARY_DIR}")
