# An application embedding volstream, built only against the installed package
# (find_package(volstream)); tests/consumer/check_install.cmake builds and runs it.
cmake_minimum_required(VERSION 3.20)
project(volstream_embed_render LANGUAGES CXX)
find_package(volstream REQUIRED)
add_executable(embed_render main.cpp)
target_compile_features(embed_render PRIVATE cxx_std_20)
target_link_libraries(embed_render PRIVATE volstream::engine volstream::io)
