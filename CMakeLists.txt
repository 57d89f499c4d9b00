# volstream: one configure for the library, the kernels, the tools, the tests and the benchmarks.
cmake_minimum_required(VERSION 3.20)
project(volstream VERSION 0.1.0 LANGUAGES C CXX)

option(VOLSTREAM_BUILD_TESTS "Build the GoogleTest suites" ON)
option(VOLSTREAM_BUILD_BENCH "Build the benchmarks" ON)
option(VOLSTREAM_BUILD_APPS "Build the volstream command-line tool" ON)
option(VOLSTREAM_BUILD_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)
option(VOLSTREAM_MPI "Distributed rendering over MPI, composited with IceT (scripts/install-deps.sh --mpi)" OFF)
set(VOLSTREAM_SANITIZE "" CACHE STRING "Sanitizers for every target: '', 'address,undefined' or 'thread'")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# --- Dependencies: all Debian 12 packages (see README) ------------------------------------------
find_package(Threads REQUIRED)
find_package(OpenCL REQUIRED)
find_package(glm REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 QUIET)
find_package(PkgConfig REQUIRED)
# Debian 12's OpenImageIOConfig.cmake points at opencv4 headers that are not installed: use pkg-config.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
if(VOLSTREAM_MPI)
  find_package(MPI REQUIRED COMPONENTS C CXX)
  # IceT from Debian's paraview-dev. Its package config (paraview-config.cmake) fails to
  # configure (VTKPython-targets.cmake names files Debian ships in other packages), so the headers
  # are found in ParaView's include folder (paraview-5.x/vtkicet/src/include) under any root CMake
  # searches, and the libraries by name; ICET_INCLUDE_DIR and ICET_*_LIBRARY override.
  set(volstream_icet_suffixes)
  foreach(v 5.13 5.12 5.11 5.10)
    list(APPEND volstream_icet_suffixes paraview-${v}/vtkicet/src/include)
  endforeach()
  find_path(ICET_INCLUDE_DIR IceT.h PATH_SUFFIXES ${volstream_icet_suffixes} vtkicet/src/include)
  find_path(ICET_MPI_INCLUDE_DIR IceTMPI.h HINTS ${ICET_INCLUDE_DIR})
  find_library(ICET_CORE_LIBRARY NAMES vtkIceTCore-pv5.11 vtkIceTCore-pv5.12 vtkIceTCore IceTCore)
  find_library(ICET_MPI_LIBRARY NAMES vtkIceTMPI-pv5.11 vtkIceTMPI-pv5.12 vtkIceTMPI IceTMPI)
  if(NOT ICET_INCLUDE_DIR OR NOT ICET_MPI_INCLUDE_DIR OR NOT ICET_CORE_LIBRARY OR NOT ICET_MPI_LIBRARY)
    message(FATAL_ERROR "VOLSTREAM_MPI needs IceT (paraview-dev) and Open MPI "
                        "(libopenmpi-dev): scripts/install-deps.sh --mpi")
  endif()
  add_library(volstream_icet INTERFACE)
  target_include_directories(volstream_icet SYSTEM INTERFACE ${ICET_INCLUDE_DIR} ${ICET_MPI_INCLUDE_DIR})
  target_link_libraries(volstream_icet INTERFACE ${ICET_MPI_LIBRARY} ${ICET_CORE_LIBRARY} MPI::MPI_C)
  message(STATUS "volstream: MPI ${MPI_CXX_VERSION}, IceT ${ICET_CORE_LIBRARY}")
endif()

# --- Build flags live on INTERFACE targets so consumers of the installed package never see them ---
add_library(volstream_warnings INTERFACE)
target_compile_options(volstream_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow=local -Wno-missing-field-initializers>)

add_library(volstream_sanitize INTERFACE)
if(VOLSTREAM_SANITIZE)
  target_compile_options(volstream_sanitize INTERFACE -fsanitize=${VOLSTREAM_SANITIZE} -fno-omit-frame-pointer)
  target_link_options(volstream_sanitize INTERFACE -fsanitize=${VOLSTREAM_SANITIZE})
endif()
# Fuzzing: every library gets libFuzzer's coverage instrumentation; only tests/fuzz links its main.
if(VOLSTREAM_BUILD_FUZZ AND CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(volstream_sanitize INTERFACE -fsanitize=fuzzer-no-link)
endif()

# Private build-only settings every volstream target links (never exported).
function(volstream_target_defaults target)
  target_link_libraries(${target} PRIVATE $<BUILD_INTERFACE:volstream_warnings>
                                          $<BUILD_INTERFACE:volstream_sanitize>)
endfunction()

# Dependencies run one way: core -> io -> engine -> apps, with kernels/shared (C99 headers) used by
# the engine and the kernels. Each target's include root holds only its own headers, so a wrong
# include fails to compile instead of relying on a comment.
add_subdirectory(kernels)
add_subdirectory(engine/core)
add_subdirectory(io)
add_subdirectory(engine)
if(VOLSTREAM_MPI)
  add_subdirectory(engine/src/distributed)
endif()
if(VOLSTREAM_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(VOLSTREAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VOLSTREAM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# --- Python module: against Debian's interpreter (the python3 first on PATH may be another) -----
# Off by default under sanitizers and fuzzing: a plain interpreter cannot load an instrumented
# extension.
if(EXISTS /usr/bin/python3 AND NOT DEFINED Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the volstream module is built for")
endif()
find_package(Python3 QUIET COMPONENTS Interpreter Development.Module)
if(Python3_FOUND)
  find_package(pybind11 CONFIG QUIET)
endif()
if(Python3_FOUND AND pybind11_FOUND AND NOT VOLSTREAM_SANITIZE AND NOT VOLSTREAM_BUILD_FUZZ)
  set(volstream_python_default ON)
else()
  set(volstream_python_default OFF)
endif()
option(VOLSTREAM_PYTHON "Build the volstream Python module (pybind11, Debian python3)"
       ${volstream_python_default})
if(VOLSTREAM_PYTHON)
  if(NOT Python3_FOUND OR NOT pybind11_FOUND)
    message(FATAL_ERROR "VOLSTREAM_PYTHON needs python3-dev and pybind11-dev (scripts/install-deps.sh)")
  endif()
  add_subdirectory(python)
endif()

# --- Install and the exported package (find_package(volstream)) ---------------------------------
install(DIRECTORY engine/core/include/ engine/include/ io/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS volstream_core volstream_kernels volstream_io volstream_engine
        EXPORT volstreamTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT volstreamTargets NAMESPACE volstream::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/volstream)
# The image module (OpenImageIO) is no part of the link interface: io loads it when first needed.
install(TARGETS volstream_image LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
configure_package_config_file(cmake/volstreamConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/volstreamConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/volstream
  PATH_VARS CMAKE_INSTALL_LIBDIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/volstreamConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/volstreamConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/volstreamConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/volstream)
