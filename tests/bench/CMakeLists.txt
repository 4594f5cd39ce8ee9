# tests/bench — the peer benchmark's forward-pass server and conv micro-benchmark (peer_bench.py;
# not installed, not tests). conv_micro calls the private conv launcher, so it needs the static
# library (the shared one hides those symbols).
add_executable(checkerpose_bench_serve bench_serve.c)
target_link_libraries(checkerpose_bench_serve PRIVATE checkerpose::checkerpose)
target_compile_options(checkerpose_bench_serve PRIVATE ${CKP_C_WARN_FLAGS})
if(NOT BUILD_SHARED_LIBS)
  add_executable(checkerpose_conv_micro conv_micro.c)
  target_include_directories(checkerpose_conv_micro PRIVATE ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(checkerpose_conv_micro PRIVATE checkerpose::checkerpose m)
  target_compile_options(checkerpose_conv_micro PRIVATE ${CKP_C_WARN_FLAGS})
endif()

# pnp_bench.py's driver: times ckp_solve_pnp_ransac and, with --confidence, the
# confidence-guided ckp_solve_pnp_ransac_conf on files of cases.
add_executable(checkerpose_pnp_bench_driver pnp_bench_driver.c)
target_link_libraries(checkerpose_pnp_bench_driver PRIVATE checkerpose::checkerpose)
target_compile_options(checkerpose_pnp_bench_driver PRIVATE ${CKP_C_WARN_FLAGS})
add_custom_target(pnp_bench_driver DEPENDS checkerpose_pnp_bench_driver)

# multi_model_bench.py's driver: N object models in one process, in one workspace or with a
# session each; peak RSS and time per image.
add_executable(checkerpose_multi_model_bench multi_model_bench.c)
target_link_libraries(checkerpose_multi_model_bench PRIVATE checkerpose::checkerpose)
target_compile_options(checkerpose_multi_model_bench PRIVATE ${CKP_C_WARN_FLAGS})
