# What every algorithm shares with the user: run folders (what lockstep may
# replace, locks), run files and checkpoints, and the sessions that use them:
# train, resume, verify, eval, export and bench train. Between algos/ and cli/.
add_library(lockstep_runner bench_train.cpp evaluate.cpp export.cpp render.cpp run_files.cpp run_folder.cpp
            session.cpp verify.cpp)
target_link_libraries(lockstep_runner PUBLIC lockstep_algos lockstep_envs lockstep_io Threads::Threads)
