# libFuzzer targets (the `fuzz` preset: clang, -fsanitize=fuzzer,address,undefined).
# `make fuzz` runs each for a minute on its seed corpus in corpus/<target>/;
# `make fuzz-smoke` (part of `make test`) for a few seconds each.
foreach(target fuzz_config fuzz_csv fuzz_hdf5)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE lockstep_runner lockstep_algos lockstep_envs lockstep_io)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
