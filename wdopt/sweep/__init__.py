"""Batch studies: a study file (rig, variables by rig path, sampler, outputs) evaluated in
compiled chunks, stored as Zarr (grids) or Parquet (samples), resumable, optionally on Dask.

Imports: ``... -> report -> runtime -> trial -> sweep -> demo -> cli``.
"""
