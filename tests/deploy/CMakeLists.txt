add_test(NAME deploy_files COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_deploy.sh ${RAF_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(deploy_files PROPERTIES LABELS deploy TIMEOUT 120)
