add_library(lockstep_engine
  digest.cpp memory.cpp pixels.cpp replay.cpp spaces.cpp table.cpp thread_pool.cpp vector_env.cpp
  wrappers.cpp ${LOCKSTEP_GIT_COMMIT_CPP})
add_dependencies(lockstep_engine lockstep_git_commit)
target_include_directories(lockstep_engine PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(lockstep_engine PUBLIC TBB::tbb Random123::Random123 xxhash::xxhash)
