# The physics core: particles, contact laws, neighbour search, walls, integrator.
# Sources are picked up by directory so that adding a model term or a wall shape is one file.
file(GLOB_RECURSE DEM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(dem_core STATIC ${DEM_CORE_SOURCES})
target_include_directories(dem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dem_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_definitions(dem_core PUBLIC EIGEN_NO_DEBUG)

add_executable(core_bench bench/core_bench.cpp)
target_link_libraries(core_bench PRIVATE dem_core CLI11::CLI11)
add_executable(geom_bench bench/geom_bench.cpp)
target_link_libraries(geom_bench PRIVATE dem_core)
add_executable(thread_scaling_probe bench/thread_scaling_probe.cpp)
target_link_libraries(thread_scaling_probe PRIVATE OpenMP::OpenMP_CXX)
add_subdirectory(jobs)
