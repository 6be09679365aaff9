# What every algorithm shares with the user: run folders (what lockstep may
# replace, locks), run files and checkpoints. Between algos/ and cli/.
add_library(lockstep_runner run_files.cpp run_folder.cpp)
target_link_libraries(lockstep_runner PUBLIC lockstep_algos lockstep_io)
