add_library(lockstep_io config.cpp config_fields.cpp csv.cpp gif.cpp hdf5.cpp json.cpp paths.cpp png.cpp)
target_link_libraries(lockstep_io PUBLIC lockstep_engine PRIVATE tomlplusplus::tomlplusplus PNG::PNG GIF::GIF HDF5::HDF5 ZLIB::ZLIB)
