# demctl: the command-line client of demd.
add_executable(demctl src/main.cpp src/output.cpp src/loop_commands.cpp src/server_simulator.cpp src/recheck.cpp
                      src/emulator_commands.cpp src/files_command.cpp src/job_pages.cpp src/plot.cpp
                      src/session.cpp src/job_commands.cpp src/data_commands.cpp)
target_include_directories(demctl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# dem_jobs: specs resolved as the jobs resolve them (the model's adhesion scaling).
target_link_libraries(demctl PRIVATE dem_service_common dem_loop dem_jobs dem_proto gRPC::grpc++ CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_link_libraries(demctl PRIVATE dem_code_version)
