# Fuzz targets for what a socket can deliver. With -DRAF_FUZZ=ON (clang,
# scripts/fuzz) each is a libFuzzer binary; in the normal build each replays
# its committed corpus (seeds and every input that ever broke a property) and
# then mutates it for RAF_FUZZ_CI_MS, as a test labelled fuzz.
set(RAF_FUZZ_CI_MS 3000 CACHE STRING "Milliseconds of corpus mutations per fuzz target in ctest")
function(raf_fuzz_target name)
  cmake_parse_arguments(F "" "" "LIBS" ${ARGN})
  foreach(lib IN LISTS F_LIBS)
    if(NOT TARGET ${lib})
      return()  # its area is not in RAF_ONLY
    endif()
  endforeach()
  if(RAF_FUZZ)
    add_executable(${name} ${name}.cpp)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    set(replay_args -runs=0)
  else()
    add_executable(${name} ${name}.cpp replay_main.cpp)
    # A few seconds of mutations of the corpus too: a short fuzzing run in CI.
    set(replay_args --mutate-ms ${RAF_FUZZ_CI_MS})
  endif()
  target_link_libraries(${name} PRIVATE ${F_LIBS} raf_warnings)
  add_test(NAME fuzz_corpus.${name}
           COMMAND ${name} ${replay_args} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set_tests_properties(fuzz_corpus.${name} PROPERTIES
                       LABELS "unit;fuzz" TIMEOUT 120
                       ENVIRONMENT "RAF_CONFIG_DIR=${RAF_SOURCE_DIR}/config")
endfunction()

raf_fuzz_target(fuzz_proto LIBS raf_proto)
raf_fuzz_target(fuzz_robot_protocol LIBS raf_clock)
raf_fuzz_target(fuzz_mechatag_image LIBS raf_mechatag)
raf_fuzz_target(fuzz_referee_engine LIBS raf_referee raf_runtime)
raf_fuzz_target(fuzz_http LIBS raf_web_gateway)
raf_fuzz_target(fuzz_display_datagram LIBS raf_clock raf_signing)
if(TARGET fuzz_http)
  target_compile_definitions(fuzz_http PRIVATE RAF_SOURCE_DIR="${RAF_SOURCE_DIR}")
endif()
