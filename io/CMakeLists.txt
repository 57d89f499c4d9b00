# File formats (volstream::io): volume readers, series, and image output. io never includes engine/.
file(GLOB VOLSTREAM_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(volstream_io STATIC ${VOLSTREAM_IO_SOURCES})
add_library(volstream::io ALIAS volstream_io)
set_target_properties(volstream_io PROPERTIES EXPORT_NAME io OUTPUT_NAME volstream_io)
target_include_directories(volstream_io PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(volstream_io PUBLIC volstream_core
  PRIVATE ZLIB::ZLIB PkgConfig::OIIO PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::XXHASH)
volstream_target_defaults(volstream_io)
