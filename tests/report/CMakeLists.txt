# raf-report's figures from the small recorded inputs in data/ (see its
# README), checked against numbers recomputed from those inputs.
if(TARGET raf-report-smooth AND TARGET raf-calibrate)
  add_test(NAME report_figures
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_report.py
                   --tool ${RAF_SOURCE_DIR}/services/report/raf-report --build ${CMAKE_BINARY_DIR}
                   --data ${CMAKE_CURRENT_SOURCE_DIR}/data --config ${RAF_SOURCE_DIR}/config
                   --shared ${RAF_SOURCE_DIR}/../shared --source ${RAF_SOURCE_DIR})
  set_tests_properties(report_figures PROPERTIES LABELS "report;unit" TIMEOUT 300)
endif()
