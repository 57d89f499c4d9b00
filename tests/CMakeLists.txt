# GoogleTest suites, one binary per module (so PoCL's first kernel compile is paid once per binary).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(volstream_test_support STATIC support/test_support.cpp)
target_include_directories(volstream_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(volstream_test_support PUBLIC volstream_core GTest::gtest PRIVATE ZLIB::ZLIB)
# Where the real datasets live (CI has ../shared/data beside the clone); VOLSTREAM_DATA_DIR overrides.
target_compile_definitions(volstream_test_support PRIVATE
  VOLSTREAM_DEFAULT_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
volstream_target_defaults(volstream_test_support)

# volstream_add_test(NAME DIR LIBS...): every DIR/*_test.cpp becomes part of test binary NAME.
function(volstream_add_test name dir)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE volstream_test_support GTest::gtest_main GTest::gmock ${ARGN})
  volstream_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "VOLSTREAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()

volstream_add_test(core_tests core volstream_core)
if(VOLSTREAM_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
volstream_add_test(io_tests io volstream_io)
if(TARGET io_tests)
  target_link_libraries(io_tests PRIVATE nlohmann_json::nlohmann_json)
  # The image module test checks that the build's own module is the one found by default.
  target_compile_definitions(io_tests PRIVATE
    VOLSTREAM_IMAGE_MODULE_FILE="$<TARGET_FILE:volstream_image>")
endif()
volstream_add_test(cl_tests engine/cl volstream_engine)
volstream_add_test(async_tests engine/async volstream_engine)
volstream_add_test(analysis_tests engine/analysis volstream_engine)
volstream_add_test(hybon_tests engine/hybon volstream_engine)
volstream_add_test(dtht_tests engine/dtht volstream_engine)
volstream_add_test(render_tests engine/render volstream_engine)
if(TARGET render_tests)
  # The renderer's double references (compositor, Gaussian table) are private headers, not
  # installed: the render tests alone see engine/src/render.
  target_include_directories(render_tests PRIVATE ${PROJECT_SOURCE_DIR}/engine/src/render)
endif()
if(VOLSTREAM_BUILD_APPS)
  volstream_add_test(app_tests apps volstream_io volstream_plot)
  if(TARGET app_tests)
    target_compile_definitions(app_tests PRIVATE VOLSTREAM_CLI="$<TARGET_FILE:volstream_cli>")
    add_dependencies(app_tests volstream_cli)
  endif()
endif()
if(VOLSTREAM_MPI AND TARGET volstream_cli)
  add_subdirectory(mpi)
endif()

# The installed package works for a consumer project: install into a scratch prefix, then
# configure and build tests/consumer against it with find_package(volstream).
add_test(NAME install_consumer
  COMMAND ${CMAKE_COMMAND}
          -DBUILD_DIR=${PROJECT_BINARY_DIR}
          -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
          -DEXAMPLE_DIR=${PROJECT_SOURCE_DIR}/apps/examples/embed_render
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_check
          -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/check_install.cmake)
set_tests_properties(install_consumer PROPERTIES TIMEOUT 600 LABELS install)
if(TARGET analysis_tests)
  target_link_libraries(analysis_tests PRIVATE nlohmann_json::nlohmann_json)
endif()
if(TARGET app_tests)
  target_link_libraries(app_tests PRIVATE nlohmann_json::nlohmann_json)
endif()
