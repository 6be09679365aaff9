add_library(lockstep_envs grid_worlds.cpp registry.cpp shaping.cpp vector_math.cpp)
target_link_libraries(lockstep_envs PUBLIC lockstep_engine PRIVATE hwy::hwy)
