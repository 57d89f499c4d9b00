# Distributed runs (issue 19, -DVOLSTREAM_MPI=ON only): MPI start-up, agreement between ranks and
# IceT compositing. MPI and IceT stay private: only the tool links this library.
add_library(volstream_distributed STATIC mpi.cpp)
target_include_directories(volstream_distributed PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(volstream_distributed PUBLIC volstream_core
                      PRIVATE MPI::MPI_CXX volstream_icet)
volstream_target_defaults(volstream_distributed)
