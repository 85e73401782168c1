add_library(cadp_util file_io.cc json.cc json_parse.cc logging.cc parallel.cc)
target_link_libraries(cadp_util PUBLIC absl::cord absl::status absl::statusor absl::strings absl::str_format
                      absl::synchronization absl::time Threads::Threads)
target_link_libraries(cadp_util PRIVATE nlohmann_json::nlohmann_json)
cadp_warnings(cadp_util)

if(CADP_BUILD_TESTS)
  cadp_test(NAME util_test SOURCES file_io_test.cc json_test.cc status_macros_test.cc rng_test.cc parallel_test.cc
            LIBS cadp_util
            LABELS util)
  target_compile_definitions(util_test PRIVATE
                             CADP_FIXTURES_DIR="${PROJECT_SOURCE_DIR}/tests/fixtures")
endif()
