# demctl against a demd_fake subprocess: exit codes, output formats, watch when piped;
# TLS, mutual TLS and tokens with certificates made at test time by openssl.
add_executable(client_tests demctl_test.cpp tls_auth_test.cpp server_simulator_test.cpp hostile_server_test.cpp
                            ${CMAKE_SOURCE_DIR}/client/src/server_simulator.cpp
                            ${CMAKE_SOURCE_DIR}/client/src/output.cpp
                            ${CMAKE_SOURCE_DIR}/client/src/plot.cpp
                            ${CMAKE_SOURCE_DIR}/client/src/job_pages.cpp)
target_include_directories(client_tests PRIVATE ${CMAKE_SOURCE_DIR}/client/src)
target_link_libraries(client_tests PRIVATE dem_fake_executor dem_loop nlohmann_json::nlohmann_json SQLite::SQLite3 GTest::gtest
                                           GTest::gtest_main)
target_compile_definitions(client_tests PRIVATE DEMD_FAKE_PATH="$<TARGET_FILE:demd_fake>"
                                                DEMCTL_PATH="$<TARGET_FILE:demctl>"
                                                MAKE_TEST_CERTS="${CMAKE_CURRENT_SOURCE_DIR}/make_test_certs.sh")
add_dependencies(client_tests demd_fake demctl)
gtest_discover_tests(client_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS service)

# The one loop end to end on the real DEM through the real demd (test preset, a few minutes).
if(TARGET dem_jobs)
  add_executable(loop_e2e_tests loop_e2e_test.cpp)
  target_link_libraries(loop_e2e_tests PRIVATE dem_fake_executor nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
  target_compile_definitions(loop_e2e_tests PRIVATE DEMD_PATH="$<TARGET_FILE:demd>" DEMCTL_PATH="$<TARGET_FILE:demctl>")
  add_dependencies(loop_e2e_tests demd demctl)
  gtest_discover_tests(loop_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 LABELS "loop;e2e" ENVIRONMENT "${DEM_TEST_ENVIRONMENT}")
endif()

# demctl plot rendered by a real headless browser (skipped where chromium is missing).
add_test(NAME plot_renders_in_a_browser
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/plot_in_browser.sh $<TARGET_FILE:demd_fake> $<TARGET_FILE:demctl>)
set_tests_properties(plot_renders_in_a_browser PROPERTIES LABELS service TIMEOUT 180 SKIP_RETURN_CODE 77)

# Snapshots through the service: fetched by demctl files (resumed half way) and read back by
# VTK's own reader (skipped where python3-vtk9 is missing).
if(TARGET dem_jobs)
  add_test(NAME snapshots_open_in_vtk
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/snapshots_in_vtk.sh $<TARGET_FILE:demd> $<TARGET_FILE:demctl>
                   ${CMAKE_CURRENT_SOURCE_DIR}/read_snapshots.py)
  set_tests_properties(snapshots_open_in_vtk PROPERTIES LABELS "service;e2e" TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
