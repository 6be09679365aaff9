cmake_minimum_required(VERSION 3.25)
project(lockstep VERSION 0.2.0 LANGUAGES C CXX)  # C: FindHDF5 probes with a C compiler

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# --- The determinism flags (DESIGN.md): fixed here, never left to defaults. ---
# The ISA level changes the bits of vectorised code, so it is a build option
# and is recorded in `lockstep --version` and every run file.
set(LOCKSTEP_ISA "x86-64-v3" CACHE STRING "Target ISA passed to -march (x86-64, x86-64-v2, x86-64-v3, x86-64-v4)")
option(LOCKSTEP_WERROR "Treat warnings as errors" ON)
option(LOCKSTEP_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(LOCKSTEP_FUZZ "Build the libFuzzer targets (tests/fuzz; the fuzz preset, clang)" OFF)

set(LOCKSTEP_FP_FLAGS "-ffp-contract=off -fno-fast-math; kernels, algos: -fno-math-errno")
# Networks and training loops: sqrt without the errno branch, so loops such as
# Adam's vectorise. It changes no result (IEEE sqrt is correctly rounded either
# way); envs/ keeps plain libm calls for Gymnasium parity.
set(LOCKSTEP_NUMERIC_FLAGS -fno-math-errno)
add_compile_options(-march=${LOCKSTEP_ISA} -ffp-contract=off -fno-fast-math -Wall -Wextra)
if(LOCKSTEP_WERROR)
  add_compile_options(-Werror)
endif()
# x86-64-v4 with GCC: the sources that inline Eigen's AVX-512 packet math
# (kernels/, bench kernels) get GCC 12's false "'__Y' may be used
# uninitialized": _mm512_undefined_ps() initialises a variable with itself.
# Those two warnings are off for those sources only, and only at v4; the
# default v3 build compiles the same code with them on (and -Werror).
set(LOCKSTEP_AVX512_EIGEN_FLAGS "")
if(LOCKSTEP_ISA STREQUAL "x86-64-v4" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(LOCKSTEP_AVX512_EIGEN_FLAGS -Wno-uninitialized -Wno-maybe-uninitialized)
endif()
# Eigen must never spawn its own threads: all parallelism goes through the
# engine's shard loop, whose reductions are ordered.
add_compile_definitions(EIGEN_DONT_PARALLELIZE)
# Eigen's GEMM takes its blocking workspace from the stack below this size and
# from the heap above it; 2 MiB covers every product here, so the training hot
# path never allocates (TBB workers have 4 MiB stacks). Global, for the ODR.
add_compile_definitions(EIGEN_STACK_ALLOCATION_LIMIT=2097152)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# --- Dependencies: Debian packages only, all through find_package. ---
find_package(TBB REQUIRED)
find_package(box2d REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Random123 REQUIRED)
find_package(xxhash REQUIRED)
find_package(hwy REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(GIF REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(GTest REQUIRED)
if(LOCKSTEP_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()
find_package(Threads REQUIRED)

# The commit goes into the binary at every build (a new commit or an edited
# tree after configuring must not be recorded as the configured one).
set(LOCKSTEP_GIT_COMMIT_CPP ${CMAKE_BINARY_DIR}/generated/engine/git_commit.cpp)
add_custom_target(lockstep_git_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR} -DOUT=${LOCKSTEP_GIT_COMMIT_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${LOCKSTEP_GIT_COMMIT_CPP}
  COMMENT "Recording the git commit")
# Once now as well, so that the file exists when the build is generated.
execute_process(COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
  -DOUT=${LOCKSTEP_GIT_COMMIT_CPP} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/git_commit.cmake)
configure_file(engine/build_info.h.in ${CMAKE_BINARY_DIR}/generated/engine/build_info.h @ONLY)

# Folders are the architecture; each is one library, dependencies point down:
# engine <- envs <- (algos) <- cli, and io <- cli.
add_subdirectory(engine)
add_subdirectory(kernels)
add_subdirectory(envs)
add_subdirectory(algos)
add_subdirectory(io)
add_subdirectory(runner)
add_subdirectory(cli)

enable_testing()
add_subdirectory(tests)
if(LOCKSTEP_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(LOCKSTEP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
