# Tests of the loop library: parsers, reductions, statistics, and the whole loop on the
# analytic stand-in simulator (seconds, no DEM).
file(GLOB DEM_LOOP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(loop_tests ${DEM_LOOP_TEST_SOURCES})
target_link_libraries(loop_tests PRIVATE dem_loop GTest::gtest GTest::gtest_main)
target_compile_definitions(loop_tests PRIVATE DEM_REPO_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(loop_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")
