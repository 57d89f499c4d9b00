# Distributed rendering and DTHT builds under mpirun (VOLSTREAM_MPI builds only; `ctest -L mpi`).
file(GLOB mpi_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(mpi_tests ${mpi_sources})
target_link_libraries(mpi_tests PRIVATE volstream_test_support GTest::gtest_main volstream_engine volstream_io
                                        nlohmann_json::nlohmann_json)
target_compile_definitions(mpi_tests PRIVATE VOLSTREAM_CLI="$<TARGET_FILE:volstream_cli>"
                                             VOLSTREAM_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(mpi_tests volstream_cli)
volstream_target_defaults(mpi_tests)
# One ctest test for the binary: the suites' inputs are generated once, not once per test.
add_test(NAME mpi_distributed COMMAND mpi_tests)
set_tests_properties(mpi_distributed PROPERTIES LABELS mpi TIMEOUT 300
                     ENVIRONMENT "VOLSTREAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

# The C++ embedding API with the application's own communicator (a split of the world), under
# mpirun at 3 and 4 ranks; built with mpi_tests, so that CI's target list builds it.
add_executable(mpi_embed_check embed_check.cpp)
target_link_libraries(mpi_embed_check PRIVATE volstream_distributed volstream_engine volstream_io
                                              MPI::MPI_CXX)
volstream_target_defaults(mpi_embed_check)
add_dependencies(mpi_tests mpi_embed_check)
foreach(n 3 4)
  add_test(NAME mpi_embed_${n}
           COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe -n ${n} $<TARGET_FILE:mpi_embed_check>
                   ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(mpi_embed_${n} PROPERTIES LABELS mpi TIMEOUT 300
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
endforeach()
