add_library(lockstep_io csv.cpp)
target_link_libraries(lockstep_io PUBLIC lockstep_engine)
