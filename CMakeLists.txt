cmake_minimum_required(VERSION 3.22)
# C is enabled because Cyclone's idlc emits C99.
project(poise VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
add_compile_options(-Wall -Wextra)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(urdfdom REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(Torch REQUIRED)

set(POISE_MODELS_DIR ${CMAKE_SOURCE_DIR}/models)

include_directories(${CMAKE_SOURCE_DIR})

# Layers, each using only those above it in this list: common < proto < replay, actor < learner;
# ik (the IK solver) uses actor; deploy wires processes, the CLI and the IK server.
add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(replay)
add_subdirectory(actor)
add_subdirectory(learner)
add_subdirectory(ik)
add_subdirectory(deploy)
add_subdirectory(bench)

enable_testing()
add_subdirectory(tests)
