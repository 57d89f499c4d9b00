# A tiny project that uses volstream only through its installed package.
cmake_minimum_required(VERSION 3.20)
project(volstream_consumer LANGUAGES CXX)
find_package(volstream REQUIRED)
add_executable(volstream_consumer main.cpp)
target_link_libraries(volstream_consumer PRIVATE volstream::engine volstream::io)
