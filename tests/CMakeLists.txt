include(GoogleTest)

add_executable(lockstep_tests test_a3c.cpp test_config.cpp test_golden.cpp test_lunar_lander.cpp test_racing.cpp test_ddpg.cpp test_sac.cpp test_minatar.cpp test_kernels.cpp test_math.cpp test_on_policy.cpp test_paths.cpp
  test_dqn.cpp test_pinned.cpp test_replay.cpp test_rng.cpp test_state.cpp test_tabular.cpp test_trpo.cpp test_vector_env.cpp)
target_link_libraries(lockstep_tests PRIVATE lockstep_cli lockstep_kernels lockstep_algos GIF::GIF GTest::gtest_main)
target_compile_definitions(lockstep_tests PRIVATE LOCKSTEP_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
  LOCKSTEP_CONFIGS="${PROJECT_SOURCE_DIR}/configs")
gtest_discover_tests(lockstep_tests PROPERTIES LABELS unit TIMEOUT 300)

# Its own binary: it replaces malloc for the whole process, which sanitizers
# do too, so it is built only without one.
option(LOCKSTEP_SANITIZER "Built with a sanitizer (skips the malloc-counting test)" OFF)
if(NOT LOCKSTEP_SANITIZER)
  add_executable(lockstep_alloc_tests test_alloc.cpp)
  target_link_libraries(lockstep_alloc_tests PRIVATE lockstep_algos GTest::gtest_main)
  gtest_discover_tests(lockstep_alloc_tests PROPERTIES LABELS unit TIMEOUT 300)
endif()

# The command line, as a user runs it.
set(LOCKSTEP $<TARGET_FILE:lockstep>)
set(DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(EXPECT ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.sh)
function(cli_test name status pattern)
  add_test(NAME cli.${name} COMMAND ${EXPECT} ${status} ${pattern} ${LOCKSTEP} ${ARGN})
  set_tests_properties(cli.${name} PROPERTIES LABELS cli TIMEOUT 120)
endfunction()

foreach(pair "CartPole-v1:cartpole" "MountainCar-v0:mountaincar" "MountainCarContinuous-v0:mountaincarcontinuous"
             "Pendulum-v1:pendulum" "Acrobot-v1:acrobot")
  string(REPLACE ":" ";" parts ${pair})
  list(GET parts 0 id)
  list(GET parts 1 file)
  cli_test(envcheck.${file} 0 " 0 mismatching rows" envcheck ${id} ${DATA}/${file}_transitions.csv --threads 2)
endforeach()
cli_test(envcheck.cliffwalking 0 " 0 mismatching rows" envcheck CliffWalking-v1 ${DATA}/cliffwalking_transitions.csv)
cli_test(envcheck.pendulum_np1 0 " 0 mismatching rows" envcheck Pendulum-v1 ${DATA}/pendulum_np1_transitions.csv --numpy 1)
cli_test(envcheck.mountaincarcontinuous_np1 0 " 0 mismatching rows"
         envcheck MountainCarContinuous-v0 ${DATA}/mountaincarcontinuous_np1_transitions.csv --numpy 1)
foreach(pair "CartPole-v1:cartpole" "Pendulum-v1:pendulum" "Acrobot-v1:acrobot")
  string(REPLACE ":" ";" parts ${pair})
  list(GET parts 0 id)
  list(GET parts 1 file)
  cli_test(envcheck_fast.${file} 0 " 0 mismatching rows" envcheck ${id} ${DATA}/${file}_transitions.csv --physics fast)
endforeach()
# A check that can fail: one perturbed next_x is reported, exit 1.
cli_test(envcheck.minatar_breakout 0 "17928 rows, 0 mismatching rows"
         envcheck MinAtar/Breakout-v1 ${DATA}/minatar/breakout_coverage_transitions.csv.gz)
cli_test(envcheck.minatar_space_invaders 0 "11908 rows, 0 mismatching rows"
         envcheck MinAtar/SpaceInvaders-v1 ${DATA}/minatar/space_invaders_coverage_transitions.csv.gz)
cli_test(bad.minatar_wrong_game 2 "missing column 'pre_"
         envcheck MinAtar/SpaceInvaders-v0 ${DATA}/minatar/breakout_transitions.csv.gz)
cli_test(envcheck.detects_mismatch 1 "1 mismatching rows" envcheck CartPole-v1 ${DATA}/bad/perturbed.csv)

cli_test(version 0 "isa: x86-64" --version)
add_test(NAME cli.version_commit
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/version_commit.sh ${PROJECT_SOURCE_DIR} ${LOCKSTEP})
set_tests_properties(cli.version_commit PROPERTIES LABELS cli SKIP_RETURN_CODE 77 TIMEOUT 60)
cli_test(envs 0 "Acrobot-v1 +Box" envs)
cli_test(bench_env_json 0 "\"digest\": \"[0-9a-f]{32}\"" bench env CartPole-v1 --num-envs 512 --steps 50 --threads 2 --json)

# Bad input: one clear line, exit status 2.
cli_test(bad.unknown_env 2 "unknown env id 'CartPole-v7'" envcheck CartPole-v7 ${DATA}/cartpole_transitions.csv)
cli_test(bad.unknown_env_bench 2 "unknown env id 'Nope-v0'" bench env Nope-v0 --steps 1)
cli_test(bad.missing_file 2 "no_such.csv: cannot open" envcheck CartPole-v1 ${DATA}/no_such.csv)
cli_test(bad.empty_file 2 "empty file" envcheck CartPole-v1 ${DATA}/bad/empty.csv)
cli_test(bad.missing_column 2 "missing column 'theta_dot'" envcheck CartPole-v1 ${DATA}/bad/missing_column.csv)
cli_test(bad.unparsable_number 2 "bad_number.csv:3: column 'x_dot': '0.0x1' is not a number"
         envcheck CartPole-v1 ${DATA}/bad/bad_number.csv)
cli_test(bad.ragged_row 2 "ragged.csv:3: 10 cells, but the header has 19" envcheck CartPole-v1 ${DATA}/bad/ragged.csv)
cli_test(bad.action_out_of_range 2 "action 5 is outside Discrete\\(2\\)" envcheck CartPole-v1 ${DATA}/bad/action_out_of_range.csv)
cli_test(bad.float_action_for_discrete 2 "action 0.5 is outside Discrete\\(2\\)" envcheck CartPole-v1 ${DATA}/bad/float_action.csv)
cli_test(bad.wrong_env_for_file 2 "missing column 'position'" envcheck MountainCar-v0 ${DATA}/cartpole_transitions.csv)
cli_test(bad.physics 2 "--physics must be 'exact' or 'fast'" bench env CartPole-v1 --physics turbo)
cli_test(bad.no_fast_physics 2 "has no fast physics" envcheck MountainCar-v0 ${DATA}/mountaincar_transitions.csv --physics fast)
cli_test(bad.zero_envs 2 "--num-envs: must be a whole number from 1 to 16777216, got .0." bench env CartPole-v1 --num-envs 0)
cli_test(bad.unknown_command 2 "frobnicate" frobnicate)

# Tabular training through the command line, and its bad input.
set(CONFIGS ${PROJECT_SOURCE_DIR}/configs)
cli_test(train.qlearning_cliff 0 "100/100 agents reach the goal. moves: 13 x100"
         train ${CONFIGS}/book/qlearning_cliff.toml --set tabular.episodes=1000 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/q --threads 2 --force)
cli_test(bad.alpha_out_of_range 2 "alpha must be in \\(0, 1\\], got 1.5"
         train ${CONFIGS}/book/sarsa_cliff.toml --set tabular.alpha=1.5 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.gamma_out_of_range 2 "gamma must be in \\[0, 1\\]"
         train ${CONFIGS}/book/sarsa_cliff.toml --set tabular.gamma=-1 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.epsilon_out_of_range 2 "epsilon must be in \\[0, 1\\]"
         train ${CONFIGS}/book/sarsa_cliff.toml --set tabular.epsilon=3 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.eval_average_tau 2 "--set a2c.eval_average_tau must be in \\[0, 1\\], got 1.5"
         train ${CONFIGS}/a2c/cartpole.toml --set a2c.eval_average_tau=1.5 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.td3_eval_average_tau 2 "--set td3.eval_average_tau must be in \\[0, 1\\], got -0.1"
         train ${CONFIGS}/td3/pendulum.toml --set td3.eval_average_tau=-0.1 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.unknown_key 2 "unknown key 'tabular.alhpa'"
         train ${CONFIGS}/book/sarsa_cliff.toml --set tabular.alhpa=0.1 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.wrong_type 2 "--set tabular.episodes must be an integer"
         train ${CONFIGS}/book/sarsa_cliff.toml --set tabular.episodes=many --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(bad.toml_syntax 2 "bad_syntax.toml:2:.*TOML syntax error" train ${DATA}/bad/bad_syntax.toml)
cli_test(bad.obstacle_outside_grid 2 "obstacle \\(x=12, y=1\\) is outside the 12x3 grid"
         train ${CONFIGS}/book/sarsa_gridworld.toml "--set=tabular.obstacles=[[4,1],[12,1]]" --out ${CMAKE_CURRENT_BINARY_DIR}/runs/bad)
cli_test(train.custom_layout 0 "10/10 agents reach the goal"
         train ${CONFIGS}/book/sarsa_gridworld.toml --set num_envs=10 --set tabular.episodes=3000
         "--set=tabular.obstacles=[[2,0],[2,1],[6,1],[6,2]]" --out ${CMAKE_CURRENT_BINARY_DIR}/runs/layout --force)
cli_test(train.path_checks 0 "path checks: 100 in the second half. each agent's usual route, moves: 13 x100. taken in 100.0% of checks"
         train ${CONFIGS}/book/qlearning_cliff.toml --set tabular.episodes=2000 --out ${CMAKE_CURRENT_BINARY_DIR}/runs/checks --force)
cli_test(bad.show_missing_run 2 "no such run folder" show ${CMAKE_CURRENT_BINARY_DIR}/runs/none)

# Python checks use Debian's interpreter (python3-h5py, python3-numpy).
set(LOCKSTEP_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with h5py and numpy for the file tests")

# Learning: the presets train to their targets through the command line, three
# seeds each, sized to seconds (label "learning").
set(CHECK_TRAINING ${CMAKE_CURRENT_SOURCE_DIR}/check_training.py)
function(learning_test name config)
  foreach(seed 1 2 3)
    add_test(NAME learning.${name}.seed${seed}
             COMMAND ${LOCKSTEP_PYTHON} ${CHECK_TRAINING} ${LOCKSTEP} ${CONFIGS}/${config} --seed ${seed} ${ARGN})
    set_tests_properties(learning.${name}.seed${seed} PROPERTIES LABELS learning TIMEOUT 300)
  endforeach()
endfunction()
learning_test(ppo_cartpole ppo/cartpole.toml --min-return 475)
learning_test(ppo_acrobot ppo/acrobot.toml --min-return -100)
learning_test(ppo_pendulum ppo/pendulum.toml --min-return -250)
learning_test(ppo_pendulum_fast ppo/pendulum_fast.toml --min-return -200)
learning_test(ppo_mountaincar_continuous ppo/mountaincar_continuous.toml
              --eval-min-return 90 --eval-min-terminated 0.9)
learning_test(a2c_cartpole a2c/cartpole.toml --min-return 475)
# TRPO (RL Zoo's settings): CartPole's greedy policy holds 500 steps (measured
# 500 on seeds 1-3, ~2 s); Pendulum with gSDE at 100k steps (greedy -161 /
# -206 / -171, ~3 s); the book's MountainCarContinuous reaches the flag.
learning_test(trpo_cartpole trpo/cartpole.toml --eval-min-return 475)
learning_test(trpo_pendulum trpo/pendulum.toml --eval-min-return -260)
learning_test(book_trpo_mountaincar_continuous book/trpo_mountaincar_continuous.toml
              --eval-min-terminated 0.9)
# The book's A3C on CartPole-v0 (W = 4, staleness 3): greedy 200 on seeds 1-3
# at 300k steps (~5 s).
learning_test(book_a3c_cartpole book/a3c_cartpole.toml --eval-min-return 195)
# A3C on LunarLander with A2C's recipe and normalised observations, 400k of
# the preset's 3M steps (~7 s): training mean 38.7 / 137.3 / 80.1 on seeds
# 1-3, where a random policy scores about -180.
learning_test(a3c_lunarlander a3c/lunarlander.toml --set total_steps=400000 --min-return 0)
# A2C on LunarLander, 400k of the preset's 3M steps (~7-15 s): training mean
# 89.9 / 83.5 / 164.2 on seeds 1-3. (Its evaluated policy, the parameter
# average, is the plain mean of every update's parameters this early: the
# unit tests check it.)
learning_test(a2c_lunarlander a2c/lunarlander.toml --set total_steps=400000 --min-return 0)
# DQN on CartPole: the greedy policy balances the pole for the whole 500 steps.
learning_test(dqn_cartpole dqn/cartpole.toml --eval-min-return 475)
# Rainbow (all six parts) on CartPole at DQN's 50k steps (~25 s a seed):
# greedy 500 on seeds 1-3.
learning_test(rainbow_cartpole rainbow/cartpole.toml --eval-min-return 475)
# DDPG and TD3 on Pendulum with RLtools-sized 64-64 nets, 12k steps (~4 s on
# one thread): greedy -140.4 / -205.8 / -148.3 (DDPG) and -141.1 / -174.1 /
# -146.9 (TD3) for seeds 1-3, where a random policy scores about -1200.
foreach(algo ddpg td3 sac)
  learning_test(${algo}_pendulum ${algo}/pendulum.toml --set total_steps=12000
                --set ${algo}.learning_starts=2000 --set ${algo}.batch_size=128
                "--set=net.actor_hidden=[64, 64]" "--set=net.critic_hidden=[64, 64]"
                --eval-min-return -300)
endforeach()
# 300k of the preset's 1M steps (~8-9 s on one thread): measured 63.2 / 71.9 / 67.0
# for seeds 1-3, where a random policy scores -184.
learning_test(ppo_lunarlander ppo/lunarlander.toml --set total_steps=300000 --min-return 0)
# MinAtar Breakout, short: PPO (the preset, 500k steps) well above the random
# policy's 0.4.
learning_test(ppo_minatar_breakout ppo/minatar_breakout.toml --set total_steps=500000 --min-return 3)
# Rainbow (all six parts), 50k of the preset's 5M steps (~25 s a seed on one
# thread): the last 100 training episodes measured 3.25 / 3.00 / 3.14 for
# seeds 1-3, where a random policy scores 0.4.
learning_test(rainbow_minatar_breakout rainbow/minatar_breakout.toml --set total_steps=50000 --min-return 2)
# The book's tabular presets, shortened: greedy evaluation (one episode per
# instance, instance i acting with agent i mod 100's table). Q-learning takes
# the 13-move edge route, SARSA a safe one of 15-17 moves (-13 would be the
# edge), and SARSA on the grid world a shortest 17-move route round the obstacles.
learning_test(tabular_qlearning_cliff book/qlearning_cliff.toml --set tabular.episodes=1000
              --eval-min-return -13 --eval-min-terminated 1)
learning_test(tabular_sarsa_cliff book/sarsa_cliff.toml --set tabular.episodes=5000
              --eval-min-return -17 --eval-max-return -14.5 --eval-min-terminated 1)
learning_test(tabular_sarsa_gridworld book/sarsa_gridworld.toml --set tabular.episodes=5000
              --eval-min-return -17 --eval-min-terminated 1)

# PPO / A2C through the command line.
set(NO_RUN ${CMAKE_CURRENT_SOURCE_DIR}/expect_no_run.sh)
set(RUNS ${CMAKE_CURRENT_BINARY_DIR}/runs)
function(bad_train_test name pattern)
  add_test(NAME cli.bad_train.${name} COMMAND ${NO_RUN} ${RUNS}/bad_${name} 2 ${pattern}
           ${LOCKSTEP} train ${ARGN} --out ${RUNS}/bad_${name})
  set_tests_properties(cli.bad_train.${name} PROPERTIES LABELS cli TIMEOUT 60)
endfunction()
bad_train_test(syntax "syntax_error.toml:4:.*TOML syntax error" ${DATA}/bad/syntax_error.toml)
bad_train_test(unknown_key "cartpole.toml: unknown key 'ppo.learning_rate'"
               ${CONFIGS}/ppo/cartpole.toml --set ppo.learning_rate=1e-3)
bad_train_test(wrong_type "--set ppo.lr must be a number, got string"
               ${CONFIGS}/ppo/cartpole.toml --set ppo.lr=fast)
bad_train_test(negative_lr "--set ppo.lr must be > 0, got -0.001"
               ${CONFIGS}/ppo/cartpole.toml --set ppo.lr=-0.001)
bad_train_test(zero_envs "--set num_envs must be in \\[1, 16777216\\], got 0"
               ${CONFIGS}/ppo/cartpole.toml --set num_envs=0)
bad_train_test(unknown_env "cartpole.toml: .*unknown env id 'CartPole-v9'"
               ${CONFIGS}/ppo/cartpole.toml --set env_id=CartPole-v9)
bad_train_test(continuous_on_discrete "cartpole.toml: key .net.head.: a Gaussian policy needs continuous actions. CartPole-v1"
               ${CONFIGS}/ppo/cartpole.toml --set net.head=gaussian)
bad_train_test(a2c_negative_gamma "--set a2c.gamma must be in \\[0, 1\\], got -0.5"
               ${CONFIGS}/a2c/cartpole.toml --set a2c.gamma=-0.5)
bad_train_test(missing_config "no_such.toml: cannot open file" ${CONFIGS}/ppo/no_such.toml)
# DQN's bad input: one line naming the key, no run folder.
set(DQN ${CONFIGS}/dqn/cartpole_cleanrl.toml)
bad_train_test(dqn_batch_over_buffer "dqn.batch_size: 128 is more than the replay holds .dqn.buffer_size 100."
               ${DQN} --set dqn.buffer_size=100)
bad_train_test(dqn_learning_starts "dqn.learning_starts: 10000 is not below total_steps 5000"
               ${DQN} --total-steps 5000)
bad_train_test(dqn_n_step "--set dqn.n_step must be in \\[1, 1000\\], got 0" ${DQN} --set dqn.n_step=0)
bad_train_test(dqn_per_alpha "--set dqn.per_alpha must be in \\[0, 1\\], got 1.5" ${DQN} --set dqn.per_alpha=1.5)
bad_train_test(dqn_continuous "env_id: DQN needs discrete actions. Pendulum-v1 has Box"
               ${DQN} --set env_id=Pendulum-v1)
bad_train_test(dqn_memory "dqn.buffer_size. needs about [0-9.]+ GiB .the replay [0-9.]+ GiB"
               ${DQN} --set dqn.buffer_size=4000000000 --total-steps 8000000000000)
# TRPO's and A3C's bad input: one line naming the key, no run folder.
set(TRPO ${CONFIGS}/trpo/cartpole.toml)
bad_train_test(trpo_delta_zero "--set trpo.target_kl must be > 0, got 0" ${TRPO} --set trpo.target_kl=0)
bad_train_test(trpo_delta_negative "--set trpo.target_kl must be > 0, got -0.01"
               ${TRPO} --set trpo.target_kl=-0.01)
bad_train_test(trpo_cg_zero "--set trpo.cg_iterations must be in \\[1, 1000\\], got 0"
               ${TRPO} --set trpo.cg_iterations=0)
bad_train_test(trpo_trunk "key 'net.trunk': TRPO needs separate actor and critic networks"
               ${TRPO} --set net.trunk=[64])
set(A3C ${CONFIGS}/book/a3c_cartpole.toml)
bad_train_test(a3c_staleness_too_large "key 'a3c.staleness' .4. must be below 'a3c.workers' .4."
               ${A3C} --set a3c.staleness=4)
bad_train_test(a3c_staleness_negative "--set a3c.staleness must not be negative, got -1"
               ${A3C} --set a3c.staleness=-1)
bad_train_test(a3c_workers_zero "--set a3c.workers must be in \\[1, 4096\\], got 0"
               ${A3C} --set a3c.workers=0)

cli_test(train.ppo_summary 0 "reward threshold 475 (reached at step [0-9]+ |not reached)"
         train ${CONFIGS}/ppo/cartpole.toml --total-steps 20480 --out ${RUNS}/ppo_short --threads 2 --force)
cli_test(bench_train_json 0 "\"steps_per_s\": [0-9.]+, \"share\": \\{\"env\""
         bench train ${CONFIGS}/ppo/cartpole.toml --warmup 1 --updates 2 --json)
cli_test(bench_train_flops 0 "\"network_gflop\": [0-9.]+, \"network_gflops\": [0-9.]+, \"measured_peak_gflops\": [0-9.]+"
         bench train ${CONFIGS}/ppo/cartpole.toml --warmup 1 --updates 2 --json)
# Off-policy learners count their passes too (acting, targets, updates).
foreach(preset dqn/cartpole_cleanrl td3/pendulum_rltools sac/pendulum_rltools)
  string(REPLACE "/" "_" name ${preset})
  cli_test(bench_train_flops_${name} 0 "\"network_gflop\": [0-9.]*[1-9][0-9.]*, \"network_gflops\": [0-9.]*[1-9]"
           bench train ${CONFIGS}/${preset}.toml --warmup 1 --warmup-seconds 0 --updates 1 --json)
endforeach()
cli_test(bench_replay_json 0 "\"n_step\": 3, \"prioritized\": true, \"batch\": 32, \"bytes\": [0-9]+, \"fill_rows_per_s\""
         bench replay --rows 10000 --n-step 3 --prioritized --seconds 0.05 --json)
cli_test(bad.bench_replay_rows 2 "--rows: fewer than n_step . frame_stack steps"
         bench replay --rows 3 --n-step 3)
cli_test(bench_train_tabular 0 "\"algo\": \"tabular\", \"env_id\": \"book/CliffWalking\".*\"optimizer\": 0[.][1-9]"
         bench train ${CONFIGS}/book/sarsa_cliff.toml --warmup 1 --warmup-seconds 0 --updates 2 --json)
cli_test(bad.eval_missing_run 2 "no_such_run: no such run folder" eval ${RUNS}/no_such_run)
# The book's PPO (its loop on 32 instances, its 1000 episodes): the car
# reaches the flag in >= 90% of evaluation episodes.
learning_test(book_ppo_mountaincar_continuous book/ppo_mountaincar_continuous.toml
              --eval-min-terminated 0.9)

# Run folders: resume, verify, corrupt and foreign files, full and unwritable disks.
# The libraries hold no fused add-subtract (envs/CMakeLists.txt: GCC's SLP
# vectoriser fuses complex-multiply shapes despite -ffp-contract=off).
add_test(NAME build.no_fused_add_subtract
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fused_ops.sh $<TARGET_FILE:lockstep_engine>
                 $<TARGET_FILE:lockstep_kernels> $<TARGET_FILE:lockstep_envs>
                 $<TARGET_FILE:lockstep_algos> $<TARGET_FILE:lockstep_io>
                 $<TARGET_FILE:lockstep_runner>)
set_tests_properties(build.no_fused_add_subtract PROPERTIES LABELS unit)
# The Python file tests drive hundreds of CLI runs: ~3x slower under the
# sanitizers (files.run_folders took more than 600 s in the asan preset).
if(LOCKSTEP_SANITIZER)
  set(FILES_TIMEOUT 1800)
else()
  set(FILES_TIMEOUT 600)
endif()
add_test(NAME files.run_folders COMMAND ${LOCKSTEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_run_files.py
         ${LOCKSTEP} ${CONFIGS})
set_tests_properties(files.run_folders PROPERTIES LABELS files TIMEOUT ${FILES_TIMEOUT})
# Kill test: SIGKILL at 20 moments (and one SIGINT), resume each time to the
# uninterrupted run's digest and episode log.
add_test(NAME files.kill_and_resume COMMAND ${LOCKSTEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/kill_test.py
         ${LOCKSTEP} ${CONFIGS}/ppo/cartpole.toml)
set_tests_properties(files.kill_and_resume PROPERTIES LABELS files TIMEOUT ${FILES_TIMEOUT})
# Safety: protected paths, what --force and export may replace, run-folder
# locks under concurrent writers, corrupt and foreign checkpoints, signals.
add_test(NAME files.safety COMMAND ${LOCKSTEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_safety.py
         ${LOCKSTEP} ${CONFIGS} ${DATA})
set_tests_properties(files.safety PROPERTIES LABELS files TIMEOUT ${FILES_TIMEOUT})
# Robustness: 400 generated argument vectors, configs, CSV and HDF5 files over
# every command: exit 0, 1 or 2 only, one error line, nothing written outside
# the sandbox (a fixed seed; `fuzz_cli.py ... CASES SEED` for other cases).
add_test(NAME files.fuzz_cli COMMAND ${LOCKSTEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_cli.py
         ${LOCKSTEP} ${CONFIGS} ${DATA} 400)
set_tests_properties(files.fuzz_cli PROPERTIES LABELS files TIMEOUT 900)
# Export: Minari and D4RL layouts read back with h5py, replayed, reproducible.
add_test(NAME files.export COMMAND ${LOCKSTEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_export.py
         ${LOCKSTEP} ${CONFIGS})
set_tests_properties(files.export PROPERTIES LABELS files TIMEOUT ${FILES_TIMEOUT})
# The same exports through Minari 0.5.3 and Gymnasium themselves, in the venv
# `make deps` makes (skipped, exit 77, without it).
set(LOCKSTEP_VENV_PYTHON ${CMAKE_SOURCE_DIR}/.venv/bin/python CACHE FILEPATH
    "Python with Minari and Gymnasium (tests/requirements.txt) for tests/test_minari.py")
add_test(NAME files.minari
         COMMAND sh -c "if [ -x \"$1\" ]; then exec \"$1\" \"$2\" \"$3\" \"$4\"; fi; echo \"skipped: no $1 (make deps makes it)\"; exit 77"
                 sh ${LOCKSTEP_VENV_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_minari.py ${LOCKSTEP} ${CONFIGS})
set_tests_properties(files.minari PROPERTIES LABELS files TIMEOUT 600 SKIP_RETURN_CODE 77)

# Numbers on the command line and in configs: parsed as what they are,
# range-checked, refused with one line naming them (never wrapped, never a crash).
set(PPO_CONFIG ${CONFIGS}/ppo/cartpole.toml)
cli_test(bad.negative_episodes 2 "--episodes: must be a whole number from 1 to" export ${RUNS}/none --format d4rl --episodes -1)
cli_test(bad.steps_past_uint64 2 "--steps: must be a whole number from 1 to .*got '18446744073709551616'"
         export ${RUNS}/none --format d4rl --steps 18446744073709551616)
cli_test(bad.exponent_episodes 2 "--episodes: must be a whole number" export ${RUNS}/none --format d4rl --episodes 1e12)
cli_test(bad.negative_seed 2 "--seed: must be a whole number from 0" train ${PPO_CONFIG} --seed -5)
cli_test(bad.negative_total_steps 2 "--total-steps: must be a whole number from 1" train ${PPO_CONFIG} --total-steps -1)
cli_test(bad.huge_total_steps 2 "--total-steps: must be a whole number from 1 to" train ${PPO_CONFIG} --total-steps 9223372036854775807)
cli_test(bad.negative_threads 2 "--threads: must be a whole number from 0 to 1024" train ${PPO_CONFIG} --threads -3)
cli_test(bad.too_many_threads 2 "--threads: must be a whole number from 0 to 1024" train ${PPO_CONFIG} --threads 100000)
cli_test(bad.negative_checkpoint_every 2 "--checkpoint-every: must be a whole number" train ${PPO_CONFIG} --checkpoint-every -1)
cli_test(bad.negative_until_step 2 "--until-step: must be a whole number" resume ${RUNS}/none --until-step -1)
cli_test(bad.negative_agent 2 "--agent: must be a whole number from 0" show ${RUNS}/none --agent -1)
cli_test(bad.huge_shard_size 2 "--shard-size: must be a whole number from 1 to 16777216"
         bench env CartPole-v1 --shard-size 18446744073709551615)
bad_train_test(lr_beyond_float32 "--set ppo.lr must be a finite number within float32's range, got 1e\\+39"
               ${PPO_CONFIG} --set ppo.lr=1e39)
bad_train_test(inf_vf_coef "--set ppo.vf_coef must be a finite number" ${PPO_CONFIG} --set ppo.vf_coef=inf)
bad_train_test(nan_grad_norm "--set ppo.max_grad_norm must be a finite number" ${PPO_CONFIG} --set ppo.max_grad_norm=nan)
bad_train_test(num_envs_wraps "--set num_envs must be in \\[1, 16777216\\], got 144115188075855872" ${PPO_CONFIG} --set num_envs=144115188075855872)
bad_train_test(rollout_needs_more_memory "this config needs about [0-9.]+ GiB .*this machine has"
               ${PPO_CONFIG} --set num_envs=10000000)
bad_train_test(huge_hidden_layers "this config needs about [0-9.]+ GiB .the networks"
               ${PPO_CONFIG} "--set=net.actor_hidden=[60000, 60000]")
bad_train_test(empty_key_part "--set .ppo.lr=1: a dotted key has an empty part" ${PPO_CONFIG} --set .ppo.lr=1)
bad_train_test(empty_value "--set ppo.lr=: no value after '='" ${PPO_CONFIG} --set ppo.lr=)
bad_train_test(two_lines_in_one_set "one key=value, on one line" ${PPO_CONFIG} "--set=ppo.lr=1\nfoo=2")
bad_train_test(empty_table_name "empty_table_name.toml: an empty key name" ${DATA}/bad/empty_table_name.toml)
# MinAtar and the pixel pipeline: what needs a grid, a discrete head or fitting kernels.
set(MINATAR_DQN ${CONFIGS}/dqn/minatar_breakout.toml)
bad_train_test(pixels_on_cartpole "key 'env.pixels': the pixel pipeline draws grid environments"
               ${PPO_CONFIG} --set env.pixels=true)
bad_train_test(conv_on_cartpole "key 'net.conv_filters': convolutions need an image observation"
               ${PPO_CONFIG} --set net.conv_filters=[16] --set net.conv_kernels=[3] --set net.conv_strides=[1])
bad_train_test(gaussian_on_minatar "key 'net.head': a Gaussian policy needs continuous actions.*MinAtar/Breakout-v1"
               ${CONFIGS}/ppo/minatar_breakout.toml --set net.head=gaussian)
bad_train_test(conv_lists_differ "one entry per convolution in each, got 1, 2 and 1"
               ${MINATAR_DQN} --set net.conv_kernels=[3,3])
bad_train_test(conv_kernel_too_large "key 'net.conv_kernels': convolution 0's kernel 11 is larger than its 10x10 input"
               ${MINATAR_DQN} --set net.conv_kernels=[11])
bad_train_test(sticky_out_of_range "env.sticky_action_prob must be in \\[0, 1\\], got 1.5"
               ${MINATAR_DQN} --set env.sticky_action_prob=1.5)
bad_train_test(unknown_game "unknown env id 'MinAtar/Pong-v0'" ${MINATAR_DQN} --set env_id=MinAtar/Pong-v0)
# LunarLander (Box2D).
set(LUNAR_PPO ${CONFIGS}/ppo/lunarlander.toml)
bad_train_test(lunar_gravity "key 'env.gravity' must be in \\(-12, 0\\)" ${LUNAR_PPO} --set env.gravity=-13)
bad_train_test(lunar_log_too_large "LunarLander with 1024 instances and a 100000000-step time limit needs about"
               ${LUNAR_PPO} --set num_envs=1024 --set ppo.rollout_steps=64 --set env.max_episode_steps=100000000)
bad_train_test(lunar_no_time_limit "LunarLander needs a time limit" ${LUNAR_PPO} --set env.max_episode_steps=0)
cli_test(bad.envcheck_box2d 2 "LunarLander-v3 has no golden transitions to replay"
         envcheck LunarLander-v3 ${DATA}/cartpole_transitions.csv)
cli_test(bench_env_lunar 0 "LunarLander-v3 \\(exact physics\\): 64 instances"
         bench env LunarLander-v3 --num-envs 64 --steps 20 --threads 2)
# DDPG.
set(DDPG_PENDULUM ${CONFIGS}/ddpg/pendulum.toml)
bad_train_test(ddpg_discrete "env_id: DDPG needs continuous \\(Box\\) actions"
               ${DDPG_PENDULUM} --set env_id=CartPole-v1)
bad_train_test(ddpg_noise_negative "ddpg.noise_scale must be >= 0, got -0.1" ${DDPG_PENDULUM} --set ddpg.noise_scale=-0.1)
bad_train_test(ddpg_tau_zero "ddpg.tau must be in \\(0, 1\\], got 0" ${DDPG_PENDULUM} --set ddpg.tau=0)
bad_train_test(ddpg_tau_above_one "ddpg.tau must be in \\(0, 1\\], got 1.5" ${DDPG_PENDULUM} --set ddpg.tau=1.5)
bad_train_test(ddpg_batch_above_capacity "ddpg.batch_size: 256 is more than the replay holds"
               ${DDPG_PENDULUM} --set ddpg.buffer_size=100)
bad_train_test(ddpg_scripted_action_size "ddpg.scripted_action: 2 values for 3 action dimensions of Racing-v0"
               ${CONFIGS}/book/ddpg_racing.toml "--set=ddpg.scripted_action=[0.0, 1.0]")
bad_train_test(episode_schedule_unknown "wrappers.episode_schedule must be .none. or .book_racing., got .book."
               ${DDPG_PENDULUM} --set wrappers.episode_schedule=\"book\")
set(TD3_PENDULUM ${CONFIGS}/td3/pendulum.toml)
bad_train_test(td3_discrete "env_id: TD3 needs continuous \\(Box\\) actions" ${TD3_PENDULUM} --set env_id=CartPole-v1)
bad_train_test(td3_noise_clip_negative "td3.target_noise_clip must be >= 0, got -1"
               ${TD3_PENDULUM} --set td3.target_noise_clip=-1)
set(SAC_PENDULUM ${CONFIGS}/sac/pendulum.toml)
bad_train_test(sac_discrete "env_id: SAC needs continuous \\(Box\\) actions" ${SAC_PENDULUM} --set env_id=CartPole-v1)
bad_train_test(sac_tau_zero "sac.tau must be in \\(0, 1\\], got 0" ${SAC_PENDULUM} --set sac.tau=0)
bad_train_test(sac_batch_above_capacity "sac.batch_size: 256 is more than the replay holds"
               ${SAC_PENDULUM} --set sac.buffer_size=100)
bad_train_test(sac_alpha_zero "sac.alpha must be > 0, got 0" ${SAC_PENDULUM} --set sac.alpha=0)
bad_train_test(sac_log_std_bounds "sac.log_std_min: 3 is not below sac.log_std_max 2"
               ${SAC_PENDULUM} --set sac.log_std_min=3)
# Racing (Box2D).
cli_test(bad.envcheck_racing 2 "Racing-v0 has no golden transitions to replay: it is lockstep's own"
         envcheck Racing-v0 ${DATA}/cartpole_transitions.csv)
cli_test(bench_env_racing 0 "Racing-v0 \\(exact physics\\): 64 instances"
         bench env Racing-v0 --num-envs 64 --steps 20 --threads 2)
# The book's Rainbow (all six parts on the pixel pipeline, a dueling head
# straight on the convolutions): a few updates, through the runner.
cli_test(train.book_rainbow_breakout 0 "done: 300 steps"
         train ${CONFIGS}/book/rainbow_breakout.toml --total-steps 300 --set dqn.learning_starts=200
         --set dqn.buffer_size=1000 --set dqn.iteration_steps=100 --threads 2
         --out ${CMAKE_CURRENT_BINARY_DIR}/runs/book_rainbow --force)
bad_train_test(pixel_buffer_too_large "dqn.buffer_size. needs about 658.5 GiB .the replay"
               ${CONFIGS}/book/dqn_breakout.toml --set dqn.buffer_size=100000000)
bad_train_test(no_env_id "no_env_id.toml: key 'env_id' is required" ${DATA}/bad/no_env_id.toml)
# (`--out ""` itself is refused as "--out: the path is empty": tests/test_safety.py; CMake drops empty arguments.)
cli_test(bad.empty_out 2 "--out: 1 required TEXT missing" train ${PPO_CONFIG} --out=)

# Configs declared once: --help-config lists every key with its default and check.
cli_test(train.help_config 0 "^ppo.lr = 0.00025$" train --help-config ppo)
cli_test(train.help_config_checks 0 "^    discount .must be in \\[0, 1\\].$" train --help-config a2c)
cli_test(train.help_config_tabular 0 "^tabular.alpha = 0.1$" train --help-config tabular)
cli_test(bad.help_config 2 "unknown algorithm 'c51' .known: ppo, a2c, a3c, trpo, dqn, ddpg, td3, sac, tabular." train --help-config c51)
cli_test(train.help_config_trpo 0 "^trpo.cg_iterations = 15$" train --help-config trpo)
cli_test(train.help_config_a3c 0 "^a3c.staleness = 0$" train --help-config a3c)
cli_test(train.help_config_dqn 0 "^dqn.double_q = false$" train --help-config dqn)
cli_test(train.help_config_td3 0 "^td3.twin_critics = true$" train --help-config td3)
cli_test(train.help_config_sac 0 "^sac.autotune = true$" train --help-config sac)
