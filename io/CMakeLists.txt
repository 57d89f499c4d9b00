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
  PRIVATE ZLIB::ZLIB PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::XXHASH ${CMAKE_DL_LIBS})
volstream_target_defaults(volstream_io)
# Zarr metadata is JSON (src/zarr_meta.cpp); header-only, so the installed package needs no lookup.
target_link_libraries(volstream_io PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
# The blosc and zfp codecs (src/codec.cpp): Debian's libblosc-dev has a pkg-config file and zfp a
# CMake package, but plain paths keep the installed volstreamConfig.cmake free of new lookups.
find_path(VOLSTREAM_BLOSC_INCLUDE blosc.h REQUIRED)
find_library(VOLSTREAM_BLOSC_LIBRARY blosc REQUIRED)
find_path(VOLSTREAM_ZFP_INCLUDE zfp.h REQUIRED)
find_library(VOLSTREAM_ZFP_LIBRARY zfp REQUIRED)
target_include_directories(volstream_io SYSTEM PRIVATE ${VOLSTREAM_BLOSC_INCLUDE}
                                                       ${VOLSTREAM_ZFP_INCLUDE})
target_link_libraries(volstream_io PRIVATE ${VOLSTREAM_BLOSC_LIBRARY} ${VOLSTREAM_ZFP_LIBRARY})
# The HDF5 and NetCDF readers (Debian libhdf5-dev, libnetcdf-dev): pkg-config finds them, and full
# library paths (not imported targets) keep volstreamConfig.cmake free of new lookups, as above.
pkg_check_modules(VOLSTREAM_HDF5 REQUIRED hdf5)
pkg_check_modules(VOLSTREAM_NETCDF REQUIRED netcdf)
target_include_directories(volstream_io SYSTEM PRIVATE ${VOLSTREAM_HDF5_INCLUDE_DIRS}
                                                       ${VOLSTREAM_NETCDF_INCLUDE_DIRS})
target_link_libraries(volstream_io PRIVATE ${VOLSTREAM_HDF5_LINK_LIBRARIES}
                                           ${VOLSTREAM_NETCDF_LINK_LIBRARIES})

# OpenImageIO and its tree of some 250 shared libraries live in this module, which io dlopen()s on
# the first image call (src/image_module.cpp), so a program that never reads or writes an image
# never loads them. The places io looks are compiled in: the build tree's file, the installed one.
add_library(volstream_image MODULE image/image_module.cpp)
set_target_properties(volstream_image PROPERTIES CXX_VISIBILITY_PRESET hidden
                                                 VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(volstream_image PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(volstream_image PRIVATE PkgConfig::OIIO)
volstream_target_defaults(volstream_image)
set_property(SOURCE src/image_module.cpp APPEND PROPERTY COMPILE_DEFINITIONS
  VOLSTREAM_IMAGE_MODULE_BUILD_PATH="$<TARGET_FILE:volstream_image>"
  VOLSTREAM_IMAGE_MODULE_INSTALL_PATH="${CMAKE_INSTALL_FULL_LIBDIR}/$<TARGET_FILE_NAME:volstream_image>"
  VOLSTREAM_IMAGE_MODULE_NAME="$<TARGET_FILE_NAME:volstream_image>")
# Whatever links io can write an image, so the module is built with it.
add_dependencies(volstream_io volstream_image)
