add_library(lockstep_envs box2d/lander_world.cpp box2d/racing.cpp box2d/racing_world.cpp grid_worlds.cpp registry.cpp shaping.cpp
  vector_math.cpp)
target_link_libraries(lockstep_envs PUBLIC lockstep_engine box2d::box2d PRIVATE hwy::hwy)
