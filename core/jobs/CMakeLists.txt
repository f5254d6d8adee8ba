# The three jobs (repose, short_feeder, long_feeder) on the core, and demrun.
# dem_params: Params by name through protobuf reflection, and SHA-256 — the one
# implementation of each that demrun, demd and demctl share (no physics needed).
add_library(dem_params STATIC src/params_text.cpp src/sha256.cpp)
target_include_directories(dem_params PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_SOURCE_DIR}/core/include)
target_link_libraries(dem_params PUBLIC dem_proto Eigen3::Eigen PRIVATE OpenSSL::Crypto)

add_library(dem_jobs STATIC
  src/feeder.cpp
  src/injector.cpp
  src/job_common.cpp
  src/job_kinds.cpp
  src/model.cpp
  src/repose.cpp
  src/run_job.cpp
  src/snapshots.cpp
  src/spec.cpp)
target_include_directories(dem_jobs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# dem_code_version: the code version recorded with every result (top-level CMakeLists.txt).
target_link_libraries(dem_jobs PUBLIC dem_core dem_proto dem_params PRIVATE nlohmann_json::nlohmann_json dem_code_version)

add_executable(demrun src/demrun_main.cpp)
target_link_libraries(demrun PRIVATE dem_jobs CLI11::CLI11)

# The job benchmark and physics-check report (bench/jobs_bench.cpp; docs/jobs.md has its figures).
add_executable(jobs_bench ${CMAKE_SOURCE_DIR}/bench/jobs_bench.cpp)
target_link_libraries(jobs_bench PRIVATE dem_jobs CLI11::CLI11)
