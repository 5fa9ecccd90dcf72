"""Offline rendering: movies (`shadie movie`), on one machine or a Dask cluster, and large
stills in tiles (`shadie render --tiles`).

Modules: `camera_path` (an orbit, or keyframes interpolated smoothly), `movie` (the
frames of a movie, its work folder, resuming, assembling the video), `cluster` (Dask:
a local cluster or a scheduler's, each worker compiling once, frames coming back
encoded). Everything here is a client of the public API (`load`, `Shader.render`)
and writes nothing but through `frames.save_image`'s atomic writes.
"""
