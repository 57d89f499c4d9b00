# OpenCL C kernels (volstream::kernels): every kernels/*.cl and kernels/shared/*.h is embedded into
# this library at build time as a raw string, so an installed volstream needs no kernel files.
# VOLSTREAM_KERNEL_DIR=<dir> at run time loads them from disk instead (for quick iteration).
file(GLOB VOLSTREAM_KERNEL_FILES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*.cl ${CMAKE_CURRENT_SOURCE_DIR}/shared/*.h)
set(VOLSTREAM_EMBEDDED_CPP ${CMAKE_CURRENT_BINARY_DIR}/embedded_kernels.cpp)
add_custom_command(
  OUTPUT ${VOLSTREAM_EMBEDDED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${VOLSTREAM_EMBEDDED_CPP}
          -DROOT=${CMAKE_CURRENT_SOURCE_DIR} "-DFILES=${VOLSTREAM_KERNEL_FILES}"
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedKernels.cmake
  DEPENDS ${VOLSTREAM_KERNEL_FILES} ${PROJECT_SOURCE_DIR}/cmake/EmbedKernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)
add_library(volstream_kernels STATIC ${VOLSTREAM_EMBEDDED_CPP})
add_library(volstream::kernels ALIAS volstream_kernels)
set_target_properties(volstream_kernels PROPERTIES EXPORT_NAME kernels OUTPUT_NAME volstream_kernels)

# kernels/shared/*.h are C99 headers included by OpenCL code as "shared/x.h" and by host code as
# "volstream/kernels/shared/x.h", the install layout. The build tree gets the same layout by copies
# under the binary dir (configure_file re-copies when a header changes), so no target needs the
# repository root on its include path.
file(GLOB VOLSTREAM_SHARED_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/shared/*.h)
set(VOLSTREAM_KERNELS_BUILD_INCLUDE ${CMAKE_CURRENT_BINARY_DIR}/include)
foreach(h ${VOLSTREAM_SHARED_HEADERS})
  get_filename_component(name ${h} NAME)
  configure_file(${h} ${VOLSTREAM_KERNELS_BUILD_INCLUDE}/volstream/kernels/shared/${name} COPYONLY)
endforeach()
target_include_directories(volstream_kernels PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${VOLSTREAM_KERNELS_BUILD_INCLUDE}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(volstream_kernels PUBLIC cxx_std_20)
install(FILES include/volstream/kernels/embedded.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/volstream/kernels)
install(FILES ${VOLSTREAM_SHARED_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/volstream/kernels/shared)
