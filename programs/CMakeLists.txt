# programs/ — the `checkerpose` command-line tool (installed) and its file readers.
#
# ckp_program_io: the tool's file access (cli_files.c: every input and output), its JSON reader
# and BOP dataset readers (models_info, scene files, detections, PLY). The tests (test_gt_codes)
# link it too; the fuzzers build the same three files with their own instrumentation (tests/fuzz).
add_library(ckp_program_io STATIC bop_io.c json.c cli_files.c)
target_include_directories(ckp_program_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ckp_program_io PUBLIC checkerpose::checkerpose m)
target_compile_options(ckp_program_io PRIVATE ${CKP_C_WARN_FLAGS})

add_executable(checkerpose_cli checkerpose_cli.c cli_options.c cli_pnp.c cli_estimate.c cli_bop.c)
set_target_properties(checkerpose_cli PROPERTIES OUTPUT_NAME checkerpose)
target_link_libraries(checkerpose_cli PRIVATE ckp_program_io checkerpose::checkerpose m)
target_compile_options(checkerpose_cli PRIVATE ${CKP_C_WARN_FLAGS})
install(TARGETS checkerpose_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
