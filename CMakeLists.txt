cmake_minimum_required(VERSION 3.22)
project(regolith VERSION 0.2.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

option(REGOLITH_BUILD_TESTS "Build the GoogleTest suites" ON)
option(REGOLITH_BUILD_BENCH "Build the Google Benchmark suites" ON)
# AddressSanitizer + UndefinedBehaviorSanitizer over Regolith's own code (see README,
# "Sanitizers"): cmake -B build-asan -DREGOLITH_SANITIZE=ON -DREGOLITH_BUILD_BENCH=OFF
option(REGOLITH_SANITIZE "Build with -fsanitize=address,undefined" OFF)
# libFuzzer targets (clang; scripts/fuzz.sh): coverage instrumentation for all of our code.
option(REGOLITH_FUZZ "build libFuzzer binaries (clang)" OFF)
if(REGOLITH_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(REGOLITH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Warnings apply to Regolith's own code; third-party headers come in as SYSTEM includes.
set(REGOLITH_WARNINGS -Wall -Wextra -Wpedantic)

find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Torch REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(ompl REQUIRED)
find_package(octomap REQUIRED)
find_package(GDAL CONFIG REQUIRED)
find_package(PROJ CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)

# OMPL ships no imported target: wrap its variables once so modules link a target.
add_library(regolith_ompl INTERFACE)
target_include_directories(regolith_ompl SYSTEM INTERFACE ${OMPL_INCLUDE_DIRS})
target_link_libraries(regolith_ompl INTERFACE ${OMPL_LIBRARIES})

add_library(regolith_octomap INTERFACE)
target_include_directories(regolith_octomap SYSTEM INTERFACE ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(regolith_octomap INTERFACE ${OCTOMAP_LIBRARIES})

# Applies the project's compile settings to one of its targets.
function(regolith_target name)
  target_compile_options(${name} PRIVATE ${REGOLITH_WARNINGS})
  target_compile_features(${name} PUBLIC cxx_std_17)
endfunction()

# The release number (regolith/Version.h), for --version and GetServerInfo.
configure_file(cmake/Version.h.in ${CMAKE_BINARY_DIR}/generated/regolith/Version.h @ONLY)
add_library(regolith_version INTERFACE)
target_include_directories(regolith_version INTERFACE ${CMAKE_BINARY_DIR}/generated)

add_subdirectory(proto)
add_subdirectory(telemetry)
add_subdirectory(classifier)
add_subdirectory(mapping)
add_subdirectory(planner)
add_subdirectory(sim)
add_subdirectory(cluster)
add_subdirectory(tuning)
add_subdirectory(api)
add_subdirectory(server)
add_subdirectory(web)
add_subdirectory(clients)
add_subdirectory(clients/view)

if(REGOLITH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(fuzz)
endif()
if(REGOLITH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
