# Benchmarks, all declared here: build/bin/bench_<name>, each ending with one key=value summary
# line; each source file says what it measures. Each links only the layer it measures.
function(cadp_bench name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  cadp_warnings(${name})
endfunction()

cadp_bench(bench_nn_throughput LIBS cadp_nn)
cadp_bench(bench_env_throughput LIBS cadp_envs)
cadp_bench(bench_learner_step LIBS cadp_learners)
target_compile_definitions(bench_learner_step PRIVATE
    CADP_BENCH_TORCH_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/bench_learner_step_torch.py")
cadp_bench(bench_gemm_backends LIBS cadp_learners cadp_envs)
cadp_bench(bench_training_throughput LIBS cadp_runtime)
cadp_bench(bench_rpc_latency LIBS cadp_client absl::flags absl::flags_parse absl::str_format)
cadp_bench(bench_file_formats LIBS cadp_client nlohmann_json::nlohmann_json)
