# run_consumer.cmake — ctest driver: install checkerpose into a staging prefix, then configure,
# build and run tests/package_consumer against it with find_package(checkerpose).
# Inputs: -DBUILD_DIR=<checkerpose build dir> -DSRC=<tests/package_consumer> -DWORK=<scratch dir>
file(REMOVE_RECURSE "${WORK}")
foreach(step
    "${CMAKE_COMMAND};--install;${BUILD_DIR};--prefix;${WORK}/stage"
    "${CMAKE_COMMAND};-S;${SRC};-B;${WORK}/build;-DCMAKE_PREFIX_PATH=${WORK}/stage"
    "${CMAKE_COMMAND};--build;${WORK}/build"
    "${WORK}/build/consumer")
  execute_process(COMMAND ${step} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "${out}${err}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "package consumer step failed (${rc}): ${step}")
  endif()
endforeach()
# pkg-config sees the installed library too.
find_program(PKG_CONFIG pkg-config)
if(PKG_CONFIG)
  set(ENV{PKG_CONFIG_PATH} "${WORK}/stage/lib/pkgconfig:${WORK}/stage/lib/x86_64-linux-gnu/pkgconfig")
  execute_process(COMMAND ${PKG_CONFIG} --libs --cflags checkerpose RESULT_VARIABLE rc OUTPUT_VARIABLE out)
  if(NOT rc EQUAL 0 OR NOT out MATCHES "-lcheckerpose")
    message(FATAL_ERROR "pkg-config checkerpose failed: ${out}")
  endif()
endif()
