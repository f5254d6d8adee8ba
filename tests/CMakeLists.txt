include(GoogleTest)
# Physics core tests: one executable, every file under tests/core.
file(GLOB DEM_CORE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp)
add_executable(core_tests ${DEM_CORE_TEST_SOURCES})
target_link_libraries(core_tests PRIVATE dem_core GTest::gtest GTest::gtest_main)
target_compile_definitions(core_tests PRIVATE DEM_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
# Tests run two at a time (ctest -j2) on two cores, so a test's OpenMP threads often have
# no core of their own. libgomp's threads spin at a join before they sleep; a spinning
# thread holds the core its partner needs, and each of a step's joins can then take a
# scheduler time slice: in one CI run a two-thread test took 340 s that takes
# 1 s alone. Waiting threads sleep at once here (OMP_WAIT_POLICY=passive), which changes
# the speed only, and the tests that compare two threads against one run alone.
set(DEM_TEST_ENVIRONMENT "OMP_WAIT_POLICY=passive")
set(DEM_TWO_THREAD_TESTS "Determinism.*:StepTimes.*:PairBatch.ASettlingBed*")
gtest_discover_tests(core_tests TEST_FILTER "-${DEM_TWO_THREAD_TESTS}" DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")
gtest_discover_tests(core_tests TEST_FILTER "${DEM_TWO_THREAD_TESTS}" DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")

foreach(dir analysis jobs server client loop slurm)
  if((DEM_WITH_SERVICE OR NOT dir MATCHES "server|client|slurm") AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
