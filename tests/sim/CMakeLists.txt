raf_test(test_sim_field SOURCES test_field_sim.cpp LIBS raf_sim LABELS sim TIMEOUT 300)
add_dependencies(test_sim_field raf-sim)
