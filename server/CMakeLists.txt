# demd: the gRPC job service. dem_server holds everything but main() so tests can start
# a server in-process with their own JobExecutor.

# Shared by demd and demctl: Params by name through reflection, kind/state names.
# The by-name setter itself is dem_params (core/jobs), the one implementation demrun uses too.
add_library(dem_service_common STATIC src/params_text.cpp)
target_include_directories(dem_service_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dem_service_common PUBLIC dem_proto dem_params)

add_library(dem_server STATIC
  src/alpha_fit.cpp
  src/auth.cpp
  src/flags.cpp
  src/job_hub.cpp
  src/log.cpp
  src/server.cpp
  src/service.cpp
  src/sha256.cpp
  src/slurm_executor.cpp
  src/sqlite.cpp
  src/store.cpp
  src/subprocess.cpp
  src/sweep.cpp
  src/worker_pool.cpp)
target_include_directories(dem_server PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  # run_job.hpp declares RunControl/Progress, used by the executor interface even when
  # the dem_jobs library itself is not built yet; types.hpp comes with core.
  ${CMAKE_SOURCE_DIR}/core/include
  ${CMAKE_SOURCE_DIR}/core/jobs/include)
target_link_libraries(dem_server
  PUBLIC dem_service_common dem_proto gRPC::grpc++ Eigen3::Eigen CLI11::CLI11
  # dem_lab_files: the measurement CSV's and the emulator file's parsers and checks,
  # shared with demctl (not the loop's statistics); dem_core: the line fits behind FitAlpha.
  PRIVATE dem_core dem_lab_files gRPC::grpc++_reflection SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads
          OpenSSL::Crypto)

# The production executor: dem::jobs when the core's jobs library exists, otherwise a
# stand-in that refuses work, so the service builds and its tests run before the core.
if(TARGET dem_jobs)
  target_sources(dem_server PRIVATE src/dem_jobs_executor.cpp)
  target_link_libraries(dem_server PUBLIC dem_jobs)
  set(DEM_SERVER_HAS_JOBS ON PARENT_SCOPE)
  message(STATUS "demd: linking dem_jobs (real DEM jobs)")
else()
  target_sources(dem_server PRIVATE src/unavailable_executor.cpp)
  set(DEM_SERVER_HAS_JOBS OFF PARENT_SCOPE)
  message(STATUS "demd: dem_jobs not found; demd will refuse jobs until it exists")
endif()

add_executable(demd src/main.cpp)
target_link_libraries(demd PRIVATE dem_server CLI11::CLI11)

# Load generator for bench/load_test.sh (not a unit test).
add_executable(demd_load ${CMAKE_SOURCE_DIR}/bench/load_test.cpp)
target_link_libraries(demd_load PRIVATE dem_proto gRPC::grpc++ CLI11::CLI11 Threads::Threads)
