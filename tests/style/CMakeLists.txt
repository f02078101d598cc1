# Every C++ source is clang-formatted (scripts/format fixes it).
add_test(NAME format COMMAND ${RAF_SOURCE_DIR}/scripts/format --check)
set_tests_properties(format PROPERTIES LABELS style TIMEOUT 120)
