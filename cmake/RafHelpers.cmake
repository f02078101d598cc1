# RAF_ONLY (optional, e.g. -DRAF_ONLY="sim;camera"): add only these
# sub-folders of services/, tests/ and bench/ (plus common, tools, proto,
# config, style), so that one area builds while another is half-written.
set(RAF_ONLY "" CACHE STRING "Only build these service/test/bench folders (empty: all)")

# Adds every direct sub-folder of the current folder that has a CMakeLists.txt,
# so that a new service or test area needs no edit of a shared file.
function(raf_add_all_subdirectories)
  file(GLOB children LIST_DIRECTORIES true RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
       ${CMAKE_CURRENT_SOURCE_DIR}/*)
  list(SORT children)
  foreach(child IN LISTS children)
    set(wanted TRUE)
    if(RAF_ONLY AND NOT child IN_LIST RAF_ONLY AND NOT child MATCHES "^(common|tools|proto|config|style)$")
      set(wanted FALSE)
    endif()
    if(wanted AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${child}/CMakeLists.txt)
      add_subdirectory(${child})
    endif()
  endforeach()
endfunction()

# raf_test(NAME SOURCES... LIBS ... [LABELS ...] [TIMEOUT s] [LOCK name]
# [SERIAL]): a GoogleTest executable registered with ctest. LOCK names a
# resource (e.g. a fixed port) that its tests must not share with other tests
# holding it. SERIAL runs each of its tests alone: one that measures a rate
# while it loads both cores itself must not share them with another test.
function(raf_test name)
  cmake_parse_arguments(T "SERIAL" "TIMEOUT;LOCK" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main raf_warnings)
  # What every test shares: child processes, loopback ports, temporary folders.
  target_include_directories(${name} PRIVATE ${RAF_SOURCE_DIR}/tests/support)
  target_compile_definitions(${name} PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}"
                                             RAF_BINARY_DIR="${CMAKE_BINARY_DIR}")
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  # What it must not share: a named resource (LOCK), or both cores (SERIAL).
  set(sharing "")
  if(T_LOCK)
    list(APPEND sharing RESOURCE_LOCK ${T_LOCK})
  endif()
  if(T_SERIAL)
    list(APPEND sharing RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}"
                                  ENVIRONMENT "RAF_CONFIG_DIR=${RAF_SOURCE_DIR}/config" ${sharing})
endfunction()
