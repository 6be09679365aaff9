add_library(lockstep_envs box2d/lander_world.cpp box2d/racing.cpp box2d/racing_world.cpp grid_worlds.cpp registry.cpp shaping.cpp
  vector_math.cpp)
target_link_libraries(lockstep_envs PUBLIC lockstep_engine box2d::box2d PRIVATE hwy::hwy)
# GCC 12's SLP vectoriser turns (a c - b d, a d + b c) into a fused
# vfmaddsub even with -ffp-contract=off, so those rotations' bits depended on
# the optimisation level (a Racing digest differed under the asan preset).
# The Box2D envs rotate forces and velocities that way; tests/fused_ops.sh
# checks that no library holds such an instruction.
set_source_files_properties(box2d/lander_world.cpp box2d/racing.cpp
                            PROPERTIES COMPILE_OPTIONS -fno-tree-slp-vectorize)
