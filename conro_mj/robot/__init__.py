"""Stage 1, the plan: module numbers, assemblies, shapes, geometry, the MJCF model."""
