# core/nn: tensors on Eigen, the autodiff tape, ops, layers, optimizers, serialization.
# The ops (ops.h) are defined by topic in ops_*.cc; ops_internal.h holds what they share.
add_library(cadp_nn
  gemm.cc
  tape.cc
  ops_products.cc
  ops_elementwise.cc
  ops_rowwise.cc
  ops_shape.cc
  ops_policy_losses.cc
  ops_reductions.cc
  ops_gru.cc
  ops_attention.cc
  parameter.cc
  layers.cc
  optim.cc
  serialize.cc
)
target_link_libraries(cadp_nn PUBLIC cadp_util Eigen3::Eigen absl::status absl::statusor
                      absl::strings)
cadp_warnings(cadp_nn)
# Eigen never threads by itself (it would with -fopenmp anywhere): our own pool owns the cores.
target_compile_definitions(cadp_nn PUBLIC EIGEN_DONT_PARALLELIZE)

# GEMM backends (gemm.h). Debian: libdnnl-dev (oneDNN 2.6 on OpenMP, one thread per caller), which
# `auto` uses where found, and libopenblas-dev (its pthread variant, run on one thread), which
# lost to Eigen on every product class here (docs/nn.md) and so only comes in when named:
# CADP_GEMM=openblas, or CADP_GEMM_WITH_OPENBLAS=ON to compare it in bench_gemm_backends and the
# backend test under `auto`.
option(CADP_GEMM_WITH_OPENBLAS "Also build OpenBLAS into core/nn for comparison (CADP_GEMM=auto)" OFF)
if(NOT CADP_GEMM MATCHES "^(auto|eigen|openblas|onednn)$")
  message(FATAL_ERROR "CADP_GEMM must be auto, eigen, openblas or onednn (got '${CADP_GEMM}')")
endif()
set(CADP_HAVE_OPENBLAS 0)
set(CADP_HAVE_ONEDNN 0)
if((CADP_GEMM STREQUAL "auto" AND CADP_GEMM_WITH_OPENBLAS) OR CADP_GEMM STREQUAL "openblas")
  find_library(CADP_OPENBLAS_LIBRARY NAMES openblas)
  find_path(CADP_OPENBLAS_INCLUDE_DIR cblas.h
            PATHS /usr/include/x86_64-linux-gnu/openblas-pthread /usr/include/openblas
            NO_DEFAULT_PATH)
  if(CADP_OPENBLAS_LIBRARY AND CADP_OPENBLAS_INCLUDE_DIR)
    set(CADP_HAVE_OPENBLAS 1)
    target_include_directories(cadp_nn PRIVATE ${CADP_OPENBLAS_INCLUDE_DIR})
    target_link_libraries(cadp_nn PRIVATE ${CADP_OPENBLAS_LIBRARY})
  elseif(CADP_GEMM STREQUAL "openblas")
    message(FATAL_ERROR "CADP_GEMM=openblas: OpenBLAS not found (apt-get install libopenblas-dev)")
  endif()
endif()
if(CADP_GEMM STREQUAL "auto" OR CADP_GEMM STREQUAL "onednn")
  find_package(dnnl CONFIG QUIET)
  if(dnnl_FOUND)
    # The OpenMP runtime's library only (gemm.cc sets its team size): compiling with -fopenmp
    # would also let Eigen start OpenMP teams of its own inside our threads.
    find_package(OpenMP REQUIRED)
    set(CADP_HAVE_ONEDNN 1)
    target_link_libraries(cadp_nn PRIVATE DNNL::dnnl ${OpenMP_CXX_LIBRARIES})
  elseif(CADP_GEMM STREQUAL "onednn")
    message(FATAL_ERROR "CADP_GEMM=onednn: oneDNN not found (apt-get install libdnnl-dev)")
  endif()
endif()
message(STATUS "CADP_GEMM=${CADP_GEMM} (OpenBLAS: ${CADP_HAVE_OPENBLAS}, oneDNN: ${CADP_HAVE_ONEDNN})")
string(TOUPPER "${CADP_GEMM}" CADP_GEMM_UPPER)
set_source_files_properties(gemm.cc PROPERTIES COMPILE_DEFINITIONS
    "CADP_HAVE_OPENBLAS=${CADP_HAVE_OPENBLAS};CADP_HAVE_ONEDNN=${CADP_HAVE_ONEDNN};CADP_GEMM_${CADP_GEMM_UPPER}=1;CADP_GEMM_CONFIG=\"${CADP_GEMM}\"")
# GCC 12 reports (maybe-)uninitialized `__Y` inside its own AVX-512 intrinsics when Eigen is
# inlined with -march=native (GCC bug 105593, fixed in GCC 13); PUBLIC so that every target built
# on the engine stays warning-clean too.
if(CADP_NATIVE_ARCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND
   CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(cadp_nn PUBLIC -Wno-maybe-uninitialized -Wno-uninitialized)
endif()

if(CADP_BUILD_TESTS)
  cadp_test(NAME nn_test
            SOURCES ops_test.cc layers_test.cc optim_test.cc serialize_test.cc composite_test.cc
                    gemm_test.cc
            LIBS cadp_nn
            LABELS nn gradcheck)
endif()

# The PyTorch oracle of the ops and layers (cadp_oracle_test: tests/oracle/nn_oracle.py).
if(CADP_BUILD_TESTS)
  cadp_oracle_test(NAME nn SOURCES oracle_test.cc LIBS cadp_nn LABELS nn)
endif()
