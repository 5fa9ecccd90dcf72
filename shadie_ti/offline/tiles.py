"""Large stills in tiles: one image as bands of rows, rendered apart and stitched.

`Shader.render(rows=(top, bottom))` renders exactly those rows of the full image, so
the bands stitch to exactly the untiled render. On a Dask cluster the bands render in
parallel (each worker compiles the shader once) and travel back as float32 arrays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def bands(height: int, count: int) -> list[tuple[int, int]]:
    """`count` bands of rows (fewer if the image has fewer rows), as even as can be."""
    count = max(1, min(count, height))
    edges = [round(height * k / count) for k in range(count + 1)]
    return [(a, b) for a, b in zip(edges, edges[1:]) if b > a]


def render_tiles(shader: str | Path, datasets: dict, arch: str, skip: bool, width: int,
                 height: int, camera: dict, tiles: int, *, workers: int | None = None,
                 scheduler: str | None = None, max_memory: int | None = None) -> np.ndarray:
    """The width x height image, rendered as `tiles` bands on a Dask cluster."""
    from .cluster import Cluster
    from .movie import MovieSpec, check_params, data_paths

    params = camera.pop("params", None) or {}
    check_params(Path(shader), params)
    render = {"width": width, "height": height, "params": params, **camera}
    image = np.zeros((height, width, 4), np.float32)
    data = list(data_paths(MovieSpec(Path(shader), Path("x"), datasets=datasets)).values())
    with Cluster(workers=workers, scheduler=scheduler) as cluster:
        for top, band in cluster.tiles(Path(shader), datasets, arch, skip, render,
                                       bands(height, tiles), params, data, max_memory):
            image[top:top + band.shape[0]] = band
    return image
