# The engine proper (volstream::engine): OpenCL runtime, async loader and caches, analysis, HYBON,
# DTHT and the renderer with its render sources. Sources are globbed per area.
file(GLOB VOLSTREAM_ENGINE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/cl/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/async/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/analysis/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/synth/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/hybon/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/dtht/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/render/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/render/sources/*.cpp)
add_library(volstream_engine STATIC ${VOLSTREAM_ENGINE_SOURCES})
add_library(volstream::engine ALIAS volstream_engine)
set_target_properties(volstream_engine PROPERTIES EXPORT_NAME engine OUTPUT_NAME volstream_engine)
target_include_directories(volstream_engine PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(volstream_engine
  PUBLIC volstream_core volstream_io volstream_kernels OpenCL::OpenCL glm::glm Threads::Threads)
# The CL headers default to the newest API; we target OpenCL 1.2 devices (PoCL, any GPU).
target_compile_definitions(volstream_engine PUBLIC CL_TARGET_OPENCL_VERSION=120)
volstream_target_defaults(volstream_engine)
# Scene files and ParaView presets are JSON; nlohmann_json is header-only, so PRIVATE suffices
# (the exported config still finds it: static libraries carry their link dependencies).
target_link_libraries(volstream_engine PRIVATE nlohmann_json::nlohmann_json)
