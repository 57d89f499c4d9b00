# Figures (line charts, heat maps) for the tool's analyze and bench output, drawn on io::Canvas;
# its own include root, so tests reach it as a public header.
add_library(volstream_plot STATIC plot/plot.cpp)
target_include_directories(volstream_plot PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/plot/include)
target_link_libraries(volstream_plot PUBLIC volstream_io)
volstream_target_defaults(volstream_plot)

# The `volstream` command-line tool: one binary, subcommands (info, analyze, ...).
file(GLOB VOLSTREAM_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/volstream/*.cpp)
add_executable(volstream_cli ${VOLSTREAM_CLI_SOURCES})
set_target_properties(volstream_cli PROPERTIES OUTPUT_NAME volstream)
target_link_libraries(volstream_cli PRIVATE volstream_engine volstream_io volstream_plot
                                            nlohmann_json::nlohmann_json)
volstream_target_defaults(volstream_cli)
if(VOLSTREAM_MPI)
  target_link_libraries(volstream_cli PRIVATE volstream_distributed)
  target_compile_definitions(volstream_cli PRIVATE VOLSTREAM_MPI=1)
endif()
# An install moved away from its prefix still finds the image module beside its lib/.
set_target_properties(volstream_cli PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
install(TARGETS volstream_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
