# core/nn: tensors on Eigen, the autodiff tape, ops, layers, optimizers, serialization.
add_library(cadp_nn
  tape.cc
  ops.cc
  parameter.cc
  layers.cc
  optim.cc
  serialize.cc
)
target_link_libraries(cadp_nn PUBLIC cadp_util Eigen3::Eigen absl::status absl::statusor
                      absl::strings)
cadp_warnings(cadp_nn)
# GCC 12 reports (maybe-)uninitialized `__Y` inside its own AVX-512 intrinsics when Eigen is
# inlined with -march=native (GCC bug 105593, fixed in GCC 13); PUBLIC so that every target built
# on the engine stays warning-clean too.
if(CADP_NATIVE_ARCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND
   CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(cadp_nn PUBLIC -Wno-maybe-uninitialized -Wno-uninitialized)
endif()

if(CADP_BUILD_TESTS)
  cadp_test(NAME nn_test
            SOURCES ops_test.cc layers_test.cc
            LIBS cadp_nn
            LABELS gradcheck)
endif()

if(CADP_BUILD_BENCHMARKS)
  add_executable(bench_nn_throughput ${PROJECT_SOURCE_DIR}/bench/bench_nn_throughput.cc)
  target_link_libraries(bench_nn_throughput PRIVATE cadp_nn)
  cadp_warnings(bench_nn_throughput)
endif()
