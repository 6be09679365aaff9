# The commands as a library (tests call them directly) and the executable.
add_library(lockstep_cli bench_env.cpp bench_kernels.cpp bench_replay.cpp bench_train_cmd.cpp envs_cmd.cpp eval_cmd.cpp render_cmd.cpp
            export_cmd.cpp inspect_cmd.cpp show_cmd.cpp train_cmd.cpp verify_cmd.cpp)
target_link_libraries(lockstep_cli PUBLIC lockstep_envs lockstep_io lockstep_kernels lockstep_algos lockstep_runner Threads::Threads)

add_executable(lockstep main.cpp)
target_link_libraries(lockstep PRIVATE lockstep_cli CLI11::CLI11)
set_source_files_properties(bench_kernels.cpp PROPERTIES COMPILE_OPTIONS "${LOCKSTEP_AVX512_EIGEN_FLAGS}")
