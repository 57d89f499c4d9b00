# Distributed rendering under mpirun (VOLSTREAM_MPI builds only; `ctest -L mpi`).
file(GLOB mpi_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(mpi_tests ${mpi_sources})
target_link_libraries(mpi_tests PRIVATE volstream_test_support GTest::gtest_main volstream_io
                                        nlohmann_json::nlohmann_json)
target_compile_definitions(mpi_tests PRIVATE VOLSTREAM_CLI="$<TARGET_FILE:volstream_cli>"
                                             VOLSTREAM_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(mpi_tests volstream_cli)
volstream_target_defaults(mpi_tests)
gtest_discover_tests(mpi_tests DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS mpi TIMEOUT 300
                                ENVIRONMENT "VOLSTREAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
