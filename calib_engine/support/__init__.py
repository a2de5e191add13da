"""What every stage leans on and none owns: atomic file writes, per-user paths, progress lines,
the BLAS thread limit and the engine's error types.

May import: the standard library and numpy only.
"""
