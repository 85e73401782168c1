# cadp-server: one superbuild for the engine (core/), the gRPC server, the clients, tests and
# benchmarks. Binaries land in build/bin/.
cmake_minimum_required(VERSION 3.25)
project(cadp_server VERSION 0.1.0 LANGUAGES CXX)

option(CADP_BUILD_TESTS "Build the unit and end-to-end tests (CTest)" ON)
option(CADP_BUILD_BENCHMARKS "Build the bench_* binaries" ON)
option(CADP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CADP_NATIVE_ARCH "Optimise for this machine (-march=native); OFF for portable x86-64" ON)
option(CADP_WERROR "Treat warnings in project code as errors" OFF)
# The float32 matrix-product library of core/nn (docs/nn.md, "GEMM backends"): `auto` uses the
# measured fastest per product class among the libraries found, `eigen` no library at all.
set(CADP_GEMM "auto" CACHE STRING "float32 GEMM backend: auto, eigen, openblas or onednn")
set_property(CACHE CADP_GEMM PROPERTY STRINGS auto eigen openblas onednn)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# Release: -O3 and no asserts; the simulator and the networks live on the hot path.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
if(CADP_NATIVE_ARCH)
  add_compile_options(-march=native)
endif()
if(CADP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
# nlohmann/json's parser behind core/util/json_parse.cc (header-only) and libzip for the zip
# container of the .npz policy files (clients/cpp/npz.cc). libzip through pkg-config: Debian's
# libzip CMake config names the zipcmp/ziptool binaries, which libzip-dev does not ship, and fails.
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip>=1.7)

# Warnings for project code only (generated protobuf code is compiled without them).
function(cadp_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow=local -Wno-sign-compare)
  if(CADP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

include_directories(${PROJECT_SOURCE_DIR})

if(CADP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# gtest_discover_tests(... PROPERTIES LABELS "a;b") keeps only the first label: CMake 3.25 writes
# the list unescaped into the generated script, escaped or not. So labels are set after discovery:
# a second CTest include file, read after the generated one, labels every test the discovery put
# in <target>_TESTS. Labels (docs/testing.md): `unit` for every test that is not `learning`, plus
# the layer (nn, agents, mixers, learners, runtime, envs, server, api, client, util) and the kind
# (gradcheck, oracle, learning).
function(cadp_label_discovered_tests target)
  set(labels ${ARGN})
  if(NOT "learning" IN_LIST labels)
    list(APPEND labels unit)
  endif()
  set(file "${CMAKE_CURRENT_BINARY_DIR}/${target}_labels.cmake")
  file(WRITE "${file}"
       "if(${target}_TESTS)\n"
       "  set_tests_properties(\${${target}_TESTS} PROPERTIES LABELS \"${labels}\")\n"
       "endif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${file}")
endfunction()

# cadp_test(NAME name SOURCES ... LIBS ... [LABELS ...]): one GoogleTest binary registered with
# CTest, labelled as cadp_label_discovered_tests says.
function(cadp_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  set_target_properties(${T_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest_main GTest::gmock)
  cadp_warnings(${T_NAME})
  gtest_discover_tests(${T_NAME} DISCOVERY_TIMEOUT 60)
  cadp_label_discovered_tests(${T_NAME} ${T_LABELS})
endfunction()

# cadp_oracle_test(NAME name SOURCES ... LIBS ... LABELS layer ...): a PyTorch oracle test. A CTest
# fixture, <name>_oracle_fixture, runs tests/oracle/<name>_oracle.py (Debian's python3-torch) into
# the build directory first; the test binary <name>_oracle_test reads it (its path, the script and
# the Python in CADP_<NAME>_ORACLE_FIXTURE, _SCRIPT and _PYTHON). Without torch the fixture and the
# tests fail; they never skip.
if(CADP_BUILD_TESTS)
set(CADP_ORACLE_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python with torch for the oracles")
function(cadp_oracle_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  string(TOUPPER ${T_NAME} upper)
  set(script ${PROJECT_SOURCE_DIR}/tests/oracle/${T_NAME}_oracle.py)
  set(fixture ${CMAKE_BINARY_DIR}/oracle/${T_NAME}_oracle.txt)
  add_test(NAME ${T_NAME}_oracle_fixture
           COMMAND ${CADP_ORACLE_PYTHON} ${script} --out ${fixture})
  list(APPEND T_LABELS oracle unit)
  set_tests_properties(${T_NAME}_oracle_fixture PROPERTIES FIXTURES_SETUP ${T_NAME}_oracle
                       LABELS "${T_LABELS}")
  set(target ${T_NAME}_oracle_test)
  add_executable(${target} ${T_SOURCES})
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(${target} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${target} PRIVATE
      CADP_${upper}_ORACLE_FIXTURE="${fixture}"
      CADP_${upper}_ORACLE_SCRIPT="${script}"
      CADP_${upper}_ORACLE_PYTHON="${CADP_ORACLE_PYTHON}")
  cadp_warnings(${target})
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60
                       PROPERTIES FIXTURES_REQUIRED ${T_NAME}_oracle)
  list(REMOVE_ITEM T_LABELS unit)
  cadp_label_discovered_tests(${target} ${T_LABELS})
endfunction()
endif()

add_subdirectory(core)
add_subdirectory(protos)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(examples)
if(CADP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(CADP_BUILD_TESTS)
  add_subdirectory(tests)
endif()

# The libraries as imported targets of the same names for fuzz/, a CMake project of its own that
# clang builds against this build's libraries (scripts/fuzz; docs/testing.md, "Fuzzing"). No
# namespace: CMake 3.25 does not rename targets inside $<LINK_LIBRARY:WHOLE_ARCHIVE,...>.
export(TARGETS cadp_util cadp_nn cadp_envs cadp_agents cadp_mixers_objects cadp_mixers
       cadp_learners cadp_rollout cadp_algorithms_objects cadp_algorithms cadp_runtime cadp_proto
       cadp_api cadp_server_lib cadp_client cadp_decentralized_policy
       FILE ${CMAKE_BINARY_DIR}/cadp-targets.cmake)
