# core/mixers: the mixer registry and the mixers (VDN, QMIX, QPLEX) on the tape, and the joint
# networks that algorithms build beside them (Weighted QMIX's feed-forward Q-hat*, QTRAN's joint
# network; not in the registry). Each mixer registers itself from its own file, which nothing else
# references, so consumers link the archive whole (cadp_mixers is that interface over
# cadp_mixers_objects).
add_library(cadp_mixers_objects STATIC registry.cc mixer.cc vdn.cc qmix.cc qplex.cc feedforward.cc
            qtran.cc)
target_link_libraries(cadp_mixers_objects PUBLIC cadp_nn cadp_util absl::status absl::statusor
                      absl::strings)
cadp_warnings(cadp_mixers_objects)
add_library(cadp_mixers INTERFACE)
target_link_libraries(cadp_mixers INTERFACE "$<LINK_LIBRARY:WHOLE_ARCHIVE,cadp_mixers_objects>")

if(CADP_BUILD_TESTS)
  cadp_test(NAME mixers_test
            SOURCES mixers_test.cc registry_test.cc
            LIBS cadp_mixers
            LABELS mixers gradcheck)
endif()
