add_library(lockstep_algos a2c.cpp a3c.cpp actor_critic.cpp continuous_control.cpp ddpg.cpp dqn.cpp env_pipeline.cpp on_policy.cpp optimizer.cpp parameter_average.cpp ppo.cpp q_network.cpp replay_loop.cpp td3.cpp trpo.cpp
  registry.cpp rollout.cpp sac.cpp
  tabular.cpp)
target_link_libraries(lockstep_algos PUBLIC lockstep_envs lockstep_kernels)
target_compile_options(lockstep_algos PRIVATE ${LOCKSTEP_NUMERIC_FLAGS})
