# Tests of the jobs library and demrun: the spec (presets, validation, hash), SHA-256,
# the feeder's barrel shape, the particle placement, and each job end to end at the `test` preset.
add_executable(job_tests
  test_sha256.cpp
  test_spec.cpp
  test_inlet_barrel.cpp
  test_injector.cpp
  test_jobs_end_to_end.cpp
  test_physics_golden.cpp
  test_contact_terms.cpp)
target_link_libraries(job_tests PRIVATE dem_jobs GTest::gtest GTest::gtest_main)
target_include_directories(job_tests PRIVATE ${CMAKE_SOURCE_DIR}/core/jobs/src)
target_compile_definitions(job_tests PRIVATE DEMRUN_PATH="$<TARGET_FILE:demrun>"
                           DEM_GOLDEN_DIR="${CMAKE_SOURCE_DIR}/tests/golden"
                           DEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(job_tests demrun)
gtest_discover_tests(job_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS jobs ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")
