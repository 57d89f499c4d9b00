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
