# raf-sim. The field renderer (this folder) and plate/ (MechaTag plates,
# its own targets).
add_library(raf_sim src/camera.cpp src/scenario.cpp src/truth_json.cpp src/scene.cpp
                    src/raygrid.cpp src/photometry.cpp src/renderer.cpp src/json_read.cpp)
target_include_directories(raf_sim PUBLIC include)
target_link_libraries(raf_sim PUBLIC raf_common ${OpenCV_LIBS} nlohmann_json::nlohmann_json
                              PRIVATE raf_warnings)
target_include_directories(raf_sim SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(raf_sim PRIVATE RAF_SIM_SOURCE_CONFIG_DIR="${RAF_SOURCE_DIR}/config")

add_executable(raf-sim src/sim_main.cpp)
target_link_libraries(raf-sim PRIVATE raf_sim raf_runtime raf_warnings)
install(TARGETS raf-sim)

raf_add_all_subdirectories()
