add_executable(bench_envs bench_envs.cpp)
target_link_libraries(bench_envs PRIVATE lockstep_envs benchmark::benchmark)

add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE lockstep_kernels benchmark::benchmark)
