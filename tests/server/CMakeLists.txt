# Service tests: queue semantics with a fake executor (no DEM), the real demd binary's
# lifecycle through demd_fake, and, once dem_jobs exists, short end-to-end DEM jobs.
add_library(dem_fake_executor STATIC fake_executor.cpp)
target_include_directories(dem_fake_executor PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dem_fake_executor PUBLIC dem_server)

add_executable(demd_fake demd_fake_main.cpp)
target_link_libraries(demd_fake PRIVATE dem_fake_executor CLI11::CLI11)

add_executable(server_tests alpha_fit_test.cpp store_sweep_test.cpp service_test.cpp restart_test.cpp
                            auth_test.cpp slurm_unit_test.cpp fault_test.cpp)
target_link_libraries(server_tests PRIVATE dem_fake_executor SQLite::SQLite3 GTest::gtest GTest::gtest_main)
target_compile_definitions(server_tests PRIVATE DEMD_FAKE_PATH="$<TARGET_FILE:demd_fake>")
add_dependencies(server_tests demd_fake)
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS service)

# Real DEM jobs at the `test` preset through demd's production executor.
if(TARGET dem_jobs)
  add_executable(server_e2e_tests e2e_dem_test.cpp)
  target_link_libraries(server_e2e_tests PRIVATE dem_server GTest::gtest GTest::gtest_main)
  target_include_directories(server_e2e_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(server_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS "service;e2e" ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")
endif()

# deploy/: one package list for .ci/run and the Dockerfile, and the files the docs name.
add_test(NAME deploy_recipes COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_deploy.sh ${CMAKE_SOURCE_DIR})
set_tests_properties(deploy_recipes PROPERTIES LABELS service TIMEOUT 30)
# The example configuration parses with demd's own flags.
add_test(NAME deploy_example_config
         COMMAND demd_fake --config ${CMAKE_SOURCE_DIR}/deploy/demd.example.toml token list --db :memory:)
set_tests_properties(deploy_example_config PROPERTIES LABELS service TIMEOUT 30)

# Fault injection on the real binary: the database's disk fills mid-sweep (a 1 MB tmpfs;
# skipped where mounting one needs root that the runner lacks).
add_test(NAME fault_disk_full_mid_sweep
         COMMAND bash ${CMAKE_SOURCE_DIR}/tests/faults/disk_full.sh $<TARGET_FILE:demd_fake> $<TARGET_FILE:demctl>)
set_tests_properties(fault_disk_full_mid_sweep PROPERTIES LABELS "service;faults" TIMEOUT 120 SKIP_RETURN_CODE 77)
