# lib/sources.cmake — the library's source files (relative to lib/), one list for every build
# that compiles them: lib/CMakeLists.txt (the library; its OpenCL-free part is the object
# library ckp_core, which tests link directly) and tests/fuzz (the libFuzzer build of that same
# part, instrumented). A new source file is added here and nowhere else.

# No OpenCL call: container format, images, crop, decoding, geometry, metrics. (status.c names
# OpenCL error codes, so it needs the OpenCL headers, not the runtime.)
set(CKP_CORE_SOURCES
  status.c alloc.c version.c crc32c.c file.c schema.c weights.c
  image.c crop.c decode.c
  linalg.c camera.c epnp.c ransac.c metrics.c)

# The OpenCL part: context and kernels (and their binaries' cache), the model's execution plan and its activation memory
# plan, sessions, the k-NN graph check (FLANN).
set(CKP_CL_SOURCES
  context.c program_cache.c tuning.c model.c network.c planner.c session.c estimate.c conv.c graph_ops.c map_ops.c knn.c)
