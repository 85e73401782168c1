# Benchmarks are built to build/bin/bench_<name>, each ending with one key=value summary line.
# Each layer registers its own benchmark beside its code (core/envs/combat: bench_env_throughput,
# core/nn: bench_nn_throughput); the sources live here in bench/.
