# libFuzzer targets (VOLSTREAM_BUILD_FUZZ=ON, clang only): one per reader and store reader, and
# one for scene JSON with ParaView presets.
# Configure a separate build dir with CC=clang CXX=clang++ -DVOLSTREAM_SANITIZE=address,undefined;
# the libraries then carry -fsanitize=fuzzer-no-link (top-level CMakeLists) and these link libFuzzer.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "VOLSTREAM_BUILD_FUZZ needs clang (libFuzzer); the fuzz targets are skipped")
  return()
endif()

add_custom_target(volstream_fuzz)
# volstream_add_fuzzer(NAME LIBS...): tests/fuzz/NAME.cpp becomes the libFuzzer binary NAME.
function(volstream_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  volstream_target_defaults(${name})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(volstream_fuzz ${name})
endfunction()

volstream_add_fuzzer(fuzz_nrrd volstream_io)
volstream_add_fuzzer(fuzz_nifti volstream_io)
volstream_add_fuzzer(fuzz_vti volstream_io)
volstream_add_fuzzer(fuzz_raw volstream_io)
volstream_add_fuzzer(fuzz_metaimage volstream_io)
volstream_add_fuzzer(fuzz_legacy_vtk volstream_io)
volstream_add_fuzzer(fuzz_slc volstream_io)
volstream_add_fuzzer(fuzz_bov volstream_io)
volstream_add_fuzzer(fuzz_zarr volstream_io)
volstream_add_fuzzer(fuzz_hdf5 volstream_io)
volstream_add_fuzzer(fuzz_netcdf volstream_io)
volstream_add_fuzzer(fuzz_tiff volstream_io)
volstream_add_fuzzer(fuzz_hybon volstream_engine)
volstream_add_fuzzer(fuzz_dtht volstream_engine)
volstream_add_fuzzer(fuzz_scene volstream_engine)
