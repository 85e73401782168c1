# core/mixers: VDN, QMIX and QPLEX on the tape.
add_library(cadp_mixers mixer.cc qmix.cc qplex.cc)
target_link_libraries(cadp_mixers PUBLIC cadp_nn cadp_util absl::status absl::statusor
                      absl::strings)
cadp_warnings(cadp_mixers)

if(CADP_BUILD_TESTS)
  cadp_test(NAME mixers_test
            SOURCES mixers_test.cc
            LIBS cadp_mixers
            LABELS mixers gradcheck)
endif()
