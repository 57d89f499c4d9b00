# Installs the build tree into WORK_DIR/prefix, then configures and builds the consumer project
# (and the embedding example of apps/examples, when EXAMPLE_DIR is set) against it with
# find_package(volstream) only, and runs each: the consumer with the image module it finds itself,
# the example with the installed module named explicitly (so the installed file is what it uses).
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc})")
endif()

# build_and_run(SOURCE BINARY_DIR EXECUTABLE [ARGS...]): configure SOURCE against the installed
# package only, build it, run BINARY_DIR/EXECUTABLE ARGS (with RUN_ENV); any failure stops the test.
function(build_and_run source binary exe)
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${source} -B ${binary} -G ${CMAKE_GENERATOR}
                          -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release
                  RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "configuring ${source} against the installed package failed (${rc})")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${binary} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "building ${source} failed (${rc})")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} -E env ${RUN_ENV} ${binary}/${exe} ${ARGN}
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "${exe} said: ${out}${err}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${exe} failed (${rc})")
  endif()
endfunction()

set(RUN_ENV "")
build_and_run(${SOURCE_DIR} ${WORK_DIR}/build volstream_consumer)
if(EXAMPLE_DIR)
  file(GLOB module ${WORK_DIR}/prefix/lib*/libvolstream_image.so)
  if(NOT module)
    message(FATAL_ERROR "the image module was not installed under ${WORK_DIR}/prefix")
  endif()
  set(RUN_ENV VOLSTREAM_IMAGE_PLUGIN=${module})
  build_and_run(${EXAMPLE_DIR} ${WORK_DIR}/example embed_render ${WORK_DIR}/example)
endif()
