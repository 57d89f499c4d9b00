# Distributed runs (issue 19, -DVOLSTREAM_MPI=ON only): MPI start-up, agreement between ranks,
# IceT compositing and the distributed frame (DistributedRender). MPI and IceT stay private: the
# headers take an opaque Comm, and the tool and the Python module link this library.
add_library(volstream_distributed STATIC mpi.cpp render.cpp)
target_include_directories(volstream_distributed PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(volstream_distributed PUBLIC volstream_core volstream_engine
                      PRIVATE MPI::MPI_CXX volstream_icet nlohmann_json::nlohmann_json)
volstream_target_defaults(volstream_distributed)
