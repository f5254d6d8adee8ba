cmake_minimum_required(VERSION 3.25)
project(powderfeed VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the physics is far too slow unoptimised to be useful.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(DEM_NATIVE "Optimise for the build machine's CPU (-march=native)" OFF)
set(DEM_OPT_FLAGS -O3)
if(DEM_NATIVE)
  # No fused multiply-adds even where the CPU has them: a result must not depend on the
  # machine that computed it (the shared database caches results), and the AVX2 pair
  # kernel must match the scalar law bit for bit.
  list(APPEND DEM_OPT_FLAGS -march=native -ffp-contract=off)
endif()
# No -ffast-math: results must be reproducible bit for bit and NaN checks must work.
add_compile_options(-Wall -Wextra "$<$<CONFIG:Release>:${DEM_OPT_FLAGS}>")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(GTest CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 of spec hashes and tokens

# Code version recorded with every result: the header dem/code_version.h, regenerated
# from git at every build (cmake/code_version.cmake says why). Targets that record the
# version link dem_code_version.
set(DEM_CODE_VERSION_HEADER ${CMAKE_BINARY_DIR}/generated/dem/code_version.h)
add_custom_target(dem_code_version_header ALL
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${DEM_CODE_VERSION_HEADER}
          -DVERSION=${PROJECT_VERSION} -P ${CMAKE_SOURCE_DIR}/cmake/code_version.cmake
  BYPRODUCTS ${DEM_CODE_VERSION_HEADER}
  COMMENT "Code version from git")
add_library(dem_code_version INTERFACE)
target_include_directories(dem_code_version INTERFACE ${CMAKE_BINARY_DIR}/generated)
add_dependencies(dem_code_version dem_code_version_header)

enable_testing()

add_subdirectory(proto)
add_subdirectory(core)
option(DEM_WITH_SERVICE "Build the gRPC server and the client" ON)
foreach(dir loop server client)
  if((DEM_WITH_SERVICE OR dir STREQUAL "loop") AND EXISTS ${CMAKE_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
add_subdirectory(tests)
