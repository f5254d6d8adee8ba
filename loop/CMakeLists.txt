# The loop with measured data (issue 5): datasets, lab reductions, the Simulator
# interface, surrogate-based calibration, diagnosis and candidate effects, reports.
# Needs only the core's analysis library: it builds without the service.
#
# dem_lab_files: the lab's files alone (the measurement CSV, the emulator file and their
# checks), what a server needs to accept them without the loop's statistics.
set(DEM_LAB_FILE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/dataset.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/simulator.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/src/emulator_file.cpp)
add_library(dem_lab_files STATIC ${DEM_LAB_FILE_SOURCES})
target_include_directories(dem_lab_files PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dem_lab_files PUBLIC dem_core nlohmann_json::nlohmann_json)

file(GLOB DEM_LOOP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM DEM_LOOP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/demloop_main.cpp ${DEM_LAB_FILE_SOURCES})
add_library(dem_loop STATIC ${DEM_LOOP_SOURCES})
target_include_directories(dem_loop PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dem_loop PUBLIC dem_lab_files dem_core Eigen3::Eigen nlohmann_json::nlohmann_json CLI11::CLI11)

add_executable(demloop src/demloop_main.cpp)
target_link_libraries(demloop PRIVATE dem_loop CLI11::CLI11 dem_code_version)

# The loop's false-positive rate on held-out DEM runs (bench/loop_heldout_null.cpp; a
# benchmark, not a unit test: its figures are in bench/RESULTS.md).
add_executable(loop_heldout_null ${CMAKE_SOURCE_DIR}/bench/loop_heldout_null.cpp)
target_link_libraries(loop_heldout_null PRIVATE dem_loop CLI11::CLI11)

# What a physics change costs with the old emulator as the new one's prior mean
# (bench/emulator_prior_sample.cpp; a benchmark: its figures are in bench/RESULTS.md).
add_executable(emulator_prior_sample ${CMAKE_SOURCE_DIR}/bench/emulator_prior_sample.cpp)
target_link_libraries(emulator_prior_sample PRIVATE dem_loop CLI11::CLI11)
