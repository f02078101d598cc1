raf_test(test_sim_field SOURCES test_field_sim.cpp LIBS raf_sim LABELS sim TIMEOUT 300)
add_dependencies(test_sim_field raf-sim)
# The benchmark's quick mode runs as a test so that it keeps working; its
# figures are ratios to baselines timed in the same run, not pass/fail.
add_test(NAME bench_sim_quick COMMAND bench_sim --quick)
set_tests_properties(bench_sim_quick PROPERTIES LABELS "sim;bench" TIMEOUT 300)
# The compositing against a direct trace uses the simulator's internal scene.
raf_test(test_sim_composite SOURCES test_composite.cpp LIBS raf_sim LABELS sim TIMEOUT 120)
target_include_directories(test_sim_composite PRIVATE ${RAF_SOURCE_DIR}/services/sim/src)
# The hard set's effects (glare, vignetting, JPEG, exposure smear) measured on the image.
raf_test(test_sim_hard_effects SOURCES test_hard_effects.cpp LIBS raf_sim LABELS sim TIMEOUT 300)
