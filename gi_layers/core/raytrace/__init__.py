"""Ray tracing through a two-level grid: CPU build (``grid``), GPU traversal (``gpu``,
``shaders/raytrace/grid.glsl``), the scene as triangles (``triangles``)."""
