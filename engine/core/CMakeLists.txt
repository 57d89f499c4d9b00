# Engine core (volstream::core): Status/Result, checks, value types, the parallel-for. io and the
# engine build on it; its include root holds only volstream/core, so core sees neither of them.
file(GLOB VOLSTREAM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(volstream_core STATIC ${VOLSTREAM_CORE_SOURCES})
add_library(volstream::core ALIAS volstream_core)
set_target_properties(volstream_core PROPERTIES EXPORT_NAME core OUTPUT_NAME volstream_core)
target_include_directories(volstream_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(volstream_core PUBLIC Threads::Threads)
target_compile_features(volstream_core PUBLIC cxx_std_20)
volstream_target_defaults(volstream_core)
