# examples/ — the `checkerpose` command-line tool.
add_executable(checkerpose_cli checkerpose_cli.c)
set_target_properties(checkerpose_cli PROPERTIES OUTPUT_NAME checkerpose)
target_link_libraries(checkerpose_cli PRIVATE checkerpose::checkerpose)
target_compile_options(checkerpose_cli PRIVATE ${CKP_C_WARN_FLAGS})
install(TARGETS checkerpose_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
