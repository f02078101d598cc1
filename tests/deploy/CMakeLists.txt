add_test(NAME deploy_files COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_deploy.sh ${RAF_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(deploy_files PROPERTIES LABELS deploy TIMEOUT 120)

# The compose file, the units and services.json agree (and the checker catches
# each kind of mismatch in mutated copies).
add_test(NAME deploy_in_step COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_in_step.py ${RAF_SOURCE_DIR}
                                     ${CMAKE_BINARY_DIR})
add_test(NAME deploy_in_step_selftest COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_in_step.py --self-test
                                              ${RAF_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(deploy_in_step deploy_in_step_selftest PROPERTIES LABELS deploy TIMEOUT 60)

# Every service tells systemd READY, feeds the watchdog from its loop, stops
# the pings when the loop stalls, and says STOPPING.
add_test(NAME deploy_notify COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/notify_test.py)
set_tests_properties(deploy_notify PROPERTIES LABELS deploy TIMEOUT 180 ENVIRONMENT "BUILD_DIR=${CMAKE_BINARY_DIR}")

# The Pi image's packages resolve for arm64 (apt's simulate mode: the package
# lists are fetched, nothing is installed).
add_test(NAME deploy_pi_arm64_resolves COMMAND ${RAF_SOURCE_DIR}/scripts/images resolve pi arm64)
set_tests_properties(deploy_pi_arm64_resolves PROPERTIES LABELS deploy TIMEOUT 300)

# The workstation image built from this build, and the round-3 demo with each
# program in its own container: ends with 8. The first run on a machine makes
# the base image (mmdebstrap, minutes); later runs reuse it.
add_test(NAME deploy_containers_round3 COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/containers_round3.sh ${RAF_SOURCE_DIR}
                                               ${CMAKE_BINARY_DIR})
set_tests_properties(deploy_containers_round3 PROPERTIES LABELS deploy TIMEOUT 1800 RUN_SERIAL TRUE
                     SKIP_RETURN_CODE 77)

# The README's first day at a venue (scripts/first-day): the Pi and the
# workstation as network namespaces, each step's commands and its check.
add_test(NAME deploy_first_day COMMAND ${RAF_SOURCE_DIR}/scripts/first-day)
set_tests_properties(deploy_first_day PROPERTIES LABELS deploy TIMEOUT 600 RUN_SERIAL TRUE SKIP_RETURN_CODE 77
                     ENVIRONMENT "BUILD_DIR=${CMAKE_BINARY_DIR}")

# Opt-in (cmake -DRAF_ARM64_TESTS=ON; CI does not run it): the Pi's arm64
# image cross-compiled here and run under qemu-user emulation, its camera and
# calibration compared with this build's. Cold (the arm64 root, the
# cross build and the base made from nothing) it takes tens of minutes.
option(RAF_ARM64_TESTS "Register deploy_pi_arm64_image (needs qemu-user-static in binfmt_misc)" OFF)
if(RAF_ARM64_TESTS)
  add_test(NAME deploy_pi_arm64_image COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/pi_arm64.sh ${RAF_SOURCE_DIR}
                                              ${CMAKE_BINARY_DIR})
  set_tests_properties(deploy_pi_arm64_image PROPERTIES LABELS deploy-arm64 TIMEOUT 7200 RUN_SERIAL TRUE
                       SKIP_RETURN_CODE 77)
endif()
