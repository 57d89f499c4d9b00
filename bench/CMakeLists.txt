# Benchmarks: Google Benchmark fixtures (bench/*_bench.cpp), each its own binary. Not run by ctest.
find_package(benchmark REQUIRED)
file(GLOB VOLSTREAM_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src IN LISTS VOLSTREAM_BENCH_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE volstream_engine volstream_io benchmark::benchmark)
  volstream_target_defaults(${name})
endforeach()
# reader_bench writes its gzip/zlib inputs and runs plain-zlib baselines itself.
if(TARGET reader_bench)
  target_link_libraries(reader_bench PRIVATE ZLIB::ZLIB)
endif()
