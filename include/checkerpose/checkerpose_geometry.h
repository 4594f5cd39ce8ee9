/* checkerpose_geometry.h — placeholder until the geometry API lands. */
