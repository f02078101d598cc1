# raf_sim_plate: the MechaTag plate renderer (pure: images and ground truth in
# memory). raf-sim-plates: writes the paper's sweeps as PNG + JSON.
add_library(raf_sim_plate src/plate.cpp)
target_include_directories(raf_sim_plate PUBLIC include)
target_link_libraries(raf_sim_plate PUBLIC raf_common opencv_core opencv_imgproc opencv_calib3d
                                           nlohmann_json::nlohmann_json PRIVATE raf_warnings)

add_executable(raf-sim-plates src/plates_main.cpp)
target_link_libraries(raf-sim-plates PRIVATE raf_sim_plate raf_runtime opencv_imgcodecs raf_warnings)
install(TARGETS raf-sim-plates)
