# lint_kernel.cmake — cmake -P script: prologue + FILE compiled by clang as OpenCL C 1.2.
file(READ "${PROLOGUE}" a)
file(READ "${FILE}" b)
file(WRITE "${TMP}.cl" "${a}\n${b}")
execute_process(COMMAND ${CLANG} -x cl -cl-std=CL1.2 -Xclang -finclude-default-header
                        -fsyntax-only -Werror "${TMP}.cl"
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "kernel lint failed for ${FILE}:\n${out}${err}")
endif()
