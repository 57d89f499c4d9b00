# The `volstream` command-line tool: one binary, subcommands (info, analyze, ...).
file(GLOB VOLSTREAM_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/volstream/*.cpp)
add_executable(volstream_cli ${VOLSTREAM_CLI_SOURCES})
set_target_properties(volstream_cli PROPERTIES OUTPUT_NAME volstream)
target_link_libraries(volstream_cli PRIVATE volstream_engine volstream_io nlohmann_json::nlohmann_json)
volstream_target_defaults(volstream_cli)
install(TARGETS volstream_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
