# The `volstream` Python package: a pybind11 extension over the engine, assembled as an importable
# package in build/python/volstream/ and installed where /usr/bin/python3 imports it.
# NO_EXTRAS: no LTO over a thin binding (slow links on small machines); visibility set below.
pybind11_add_module(volstream_python MODULE NO_EXTRAS
  src/module.cpp
  src/volume.cpp
  src/hybon.cpp
  src/dtht.cpp
  src/renderer.cpp
  src/comm.cpp)
set_target_properties(volstream_python PROPERTIES
  OUTPUT_NAME _volstream
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/volstream
  CXX_VISIBILITY_PRESET hidden)
target_link_libraries(volstream_python PRIVATE volstream::engine volstream::io
                                               nlohmann_json::nlohmann_json)
volstream_target_defaults(volstream_python)
# With -DVOLSTREAM_MPI=ON the module takes mpi4py communicators (python/src/comm.h): it needs
# mpi4py's C header, found through the interpreter that will import the module.
if(VOLSTREAM_MPI)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import mpi4py; print(mpi4py.get_include())"
                  OUTPUT_VARIABLE mpi4py_include OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE mpi4py_rc ERROR_QUIET)
  if(NOT mpi4py_rc EQUAL 0 OR NOT EXISTS "${mpi4py_include}/mpi4py/mpi4py.h")
    message(FATAL_ERROR "VOLSTREAM_MPI with the Python module needs mpi4py for "
                        "${Python3_EXECUTABLE} (scripts/install-deps.sh --mpi installs "
                        "python3-mpi4py), or -DVOLSTREAM_PYTHON=OFF")
  endif()
  target_include_directories(volstream_python PRIVATE ${mpi4py_include})
  target_link_libraries(volstream_python PRIVATE volstream_distributed MPI::MPI_CXX)
  target_compile_definitions(volstream_python PRIVATE VOLSTREAM_MPI=1)
else()
  target_compile_definitions(volstream_python PRIVATE VOLSTREAM_MPI=0)
endif()

# The pure-Python half sits beside the extension so that PYTHONPATH=build/python imports it.
set(volstream_python_sources __init__.py hybon.py dtht.py)
foreach(f IN LISTS volstream_python_sources)
  configure_file(volstream/${f} ${CMAKE_CURRENT_BINARY_DIR}/volstream/${f} COPYONLY)
endforeach()

# Installed under the prefix where its Python looks: Debian's python3 imports from
# PREFIX/lib/python3.X/dist-packages for PREFIX /usr/local (its posix_local scheme), which is
# CMake's default prefix; Python3_SITEARCH (/usr/lib/python3/dist-packages) belongs to Debian's
# own packages. Relative, so `cmake --install --prefix P` keeps it under P.
if(NOT DEFINED VOLSTREAM_PYTHON_INSTALL_DIR)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c
      "import os, sys, sysconfig; s = sysconfig.get_default_scheme(); base = '/usr/local' if s == 'posix_local' else sys.prefix; print(os.path.relpath(sysconfig.get_paths()['purelib'], base))"
    OUTPUT_VARIABLE purelib OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE purelib_rc)
  if(NOT purelib_rc EQUAL 0 OR purelib STREQUAL "")
    set(purelib ${Python3_SITEARCH})
  endif()
  set(VOLSTREAM_PYTHON_INSTALL_DIR ${purelib} CACHE PATH
      "Where cmake --install puts the volstream Python package (relative: under the prefix)")
endif()
install(TARGETS volstream_python LIBRARY DESTINATION ${VOLSTREAM_PYTHON_INSTALL_DIR}/volstream)
foreach(f IN LISTS volstream_python_sources)
  install(FILES volstream/${f} DESTINATION ${VOLSTREAM_PYTHON_INSTALL_DIR}/volstream)
endforeach()

if(VOLSTREAM_BUILD_TESTS)
  # The CLI comparisons skip visibly when the tool is not built (VOLSTREAM_BUILD_APPS=OFF).
  set(env "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}" "VOLSTREAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
          "PYTHONDONTWRITEBYTECODE=1")
  if(TARGET volstream_cli)
    list(APPEND env "VOLSTREAM_CLI=$<TARGET_FILE:volstream_cli>")
  endif()
  # One ctest entry per test file keeps failures readable; all share the build-tree package.
  file(GLOB volstream_python_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(t IN LISTS volstream_python_tests)
    get_filename_component(stem ${t} NAME_WE)
    add_test(NAME python.${stem}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -rs -p no:cacheprovider ${t})
    set_tests_properties(python.${stem} PROPERTIES LABELS python ENVIRONMENT "${env}")
  endforeach()
  # The example stays runnable: it runs as a test (its figures land in the build tree).
  add_test(NAME python.notebook_example
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/apps/examples/notebook.py
                   ${CMAKE_CURRENT_BINARY_DIR}/notebook-out)
  set_tests_properties(python.notebook_example PROPERTIES LABELS python ENVIRONMENT "${env}")
  # MPI builds: the module with an mpi4py communicator under mpirun (`ctest -L mpi`).
  if(VOLSTREAM_MPI)
    foreach(n 2 3)
      add_test(NAME python.mpi_render_${n}
               COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe -n ${n} ${Python3_EXECUTABLE}
                       ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi_render_check.py)
      set_tests_properties(python.mpi_render_${n} PROPERTIES LABELS mpi TIMEOUT 300
                           ENVIRONMENT "${env};OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
    endforeach()
  endif()
endif()
