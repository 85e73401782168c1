# libFuzzer targets: build-fuzz/fuzz_<name>, one per decoder that reads bytes from outside
# (docs/testing.md, "Fuzzing"). A CMake project of its own, compiled by clang (libFuzzer is
# clang's), against the libraries of a normal build (CADP_BUILD_DIR, made by gcc): the decoders a
# target fuzzes are compiled again here, with libFuzzer's coverage instrumentation, ASan and
# UBSan, and linked ahead of that build's copies; the numeric engine under them keeps its normal
# build (it is sanitizer-tested by the CADP_SANITIZE test build instead). This keeps the build to
# a few minutes on two cores, where a sanitized clang build of everything takes half an hour.
# scripts/fuzz configures, builds and runs it.
cmake_minimum_required(VERSION 3.25)
project(cadp_fuzz LANGUAGES C CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "fuzz/ needs clang: cmake -S fuzz -DCMAKE_CXX_COMPILER=clang++ (scripts/fuzz)")
endif()
set(CADP_BUILD_DIR "" CACHE PATH "A configured and built cadp-server build directory")
if(NOT EXISTS "${CADP_BUILD_DIR}/cadp-targets.cmake")
  message(FATAL_ERROR "CADP_BUILD_DIR=${CADP_BUILD_DIR} holds no cadp-targets.cmake: build the "
                      "project first (scripts/setup)")
endif()
get_filename_component(CADP_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
# -O1 and line tables: fast enough to fuzz, and stack traces that name source lines.
add_compile_options(-O1 -gline-tables-only -march=native -fno-omit-frame-pointer
                    -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                    -Wall -Wextra -Wno-sign-compare -Wno-unused-parameter
                    -Wno-unknown-warning-option)
add_link_options(-fsanitize=address,undefined)

# What the imported libraries link against, found as the main build finds it.
find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip>=1.7)
find_package(dnnl CONFIG QUIET)
include("${CADP_BUILD_DIR}/cadp-targets.cmake")
include_directories(${CADP_SOURCE_DIR})

# The decoders, instrumented; object libraries so that each is compiled once.
function(cadp_instrumented name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  list(TRANSFORM ARG_SOURCES PREPEND "${CADP_SOURCE_DIR}/")
  add_library(${name} OBJECT ${ARG_SOURCES})
  target_link_libraries(${name} PUBLIC ${ARG_LIBS})
endfunction()
cadp_instrumented(fuzzed_json SOURCES core/util/json.cc core/util/json_parse.cc LIBS cadp_util)
cadp_instrumented(fuzzed_tensor_codec SOURCES protos/tensor_codec.cc LIBS cadp_api)
cadp_instrumented(fuzzed_run_config SOURCES core/runtime/run_config.cc LIBS cadp_runtime)
cadp_instrumented(fuzzed_archive SOURCES core/nn/serialize.cc LIBS cadp_nn)
cadp_instrumented(fuzzed_checkpoint SOURCES core/runtime/run_checkpoint.cc core/runtime/run_files.cc
                  LIBS cadp_runtime)
cadp_instrumented(fuzzed_policy_file
                  SOURCES clients/cpp/npz.cc clients/cpp/policy_file.cc
                          clients/cpp/decentralized_policy.cc
                  LIBS cadp_decentralized_policy)
file(GLOB server_sources RELATIVE ${CADP_SOURCE_DIR} ${CADP_SOURCE_DIR}/server/*.cc)
list(FILTER server_sources EXCLUDE REGEX "(_test|main)\\.cc$")
cadp_instrumented(fuzzed_server SOURCES ${server_sources} LIBS cadp_server_lib)

set(CADP_FUZZ_TARGETS)
function(cadp_fuzz name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  # Instrumented objects first: the linker then takes no archive member that defines them again.
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set(CADP_FUZZ_TARGETS ${CADP_FUZZ_TARGETS} ${name} PARENT_SCOPE)
endfunction()

cadp_fuzz(fuzz_tensor_codec LIBS fuzzed_tensor_codec cadp_api cadp_util)
cadp_fuzz(fuzz_run_config LIBS fuzzed_run_config fuzzed_json cadp_runtime)
cadp_fuzz(fuzz_npz LIBS fuzzed_policy_file fuzzed_json cadp_decentralized_policy)
cadp_fuzz(fuzz_tensor_archive LIBS fuzzed_archive cadp_nn)
cadp_fuzz(fuzz_checkpoint LIBS fuzzed_checkpoint fuzzed_archive fuzzed_run_config fuzzed_json
          cadp_runtime)
cadp_fuzz(fuzz_services LIBS fuzzed_server fuzzed_tensor_codec fuzzed_checkpoint fuzzed_archive
          fuzzed_run_config fuzzed_json cadp_server_lib)
target_compile_definitions(fuzz_checkpoint PRIVATE
    CADP_FIXTURE_RUN="${CADP_SOURCE_DIR}/tests/fixtures/runs/qplex_cadp-3m-v1")
target_compile_definitions(fuzz_services PRIVATE
    CADP_FIXTURE_RUN="${CADP_SOURCE_DIR}/tests/fixtures/runs/qplex_cadp-3m-v1")
