raf_test(test_mechatag_plate SOURCES test_plate.cpp LIBS raf_sim_plate LABELS unit TIMEOUT 120)
