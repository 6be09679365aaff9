add_library(lockstep_kernels init.cpp linear.cpp network.cpp)
target_link_libraries(lockstep_kernels PUBLIC lockstep_engine Eigen3::Eigen PRIVATE xxhash::xxhash)
target_compile_options(lockstep_kernels PRIVATE ${LOCKSTEP_NUMERIC_FLAGS} ${LOCKSTEP_AVX512_EIGEN_FLAGS})
