"""A field of one rock mesh placed many times: the scene every instancing benchmark uses.

Why one module: the tracer's benchmark (``scripts/bench_instancing.py``, numpy scenes),
the field against Cycles (``scripts/bench_field.py``) and the instancing axis of
``gilayers bench --scaling`` (``gilayers_dev/bench.py``) must measure the same rock
over the same ground, so their numbers can be set side by side. The rock is numpy
alone (no Blender: the tracer's benchmarks run without bpy); ``build_field`` makes
the .blend form, collection instances of one mesh, as a user's scatter would be.
"""

from __future__ import annotations

import numpy as np

SPACING = 6.0  # rock radius about 1: a rock per 6 x 6 units of ground, whatever the count
AO_DISTANCE = 1.0  # one rock radius: a rock darkens the ground beside it and its neighbours little


def sphere(subdivisions: int) -> np.ndarray:
    """Unit sphere triangles (T, 3, 3): an octahedron subdivided, pushed onto the sphere."""
    o = np.eye(3)
    faces = []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                a, b, c = sx * o[0], sy * o[1], sz * o[2]
                faces.append([a, b, c] if sx * sy * sz > 0 else [a, c, b])
    tris = np.array(faces, np.float64)
    for _ in range(subdivisions):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tris / np.linalg.norm(tris, axis=-1, keepdims=True)


def rock_triangles(triangles: int) -> int:
    """The triangle count ``rock(triangles)`` has: 8 * 4^k, the first at least ``triangles``."""
    count = 8
    while count < triangles:
        count *= 4
    return count


def rock(triangles: int) -> np.ndarray:
    """A unit sphere of ``rock_triangles(triangles)`` triangles, its radius bumped by a
    few low-frequency waves so no two views of a rotated copy are alike."""
    subdivisions = int(round(np.log(rock_triangles(triangles) / 8) / np.log(4)))
    unit = sphere(subdivisions)
    bump = 1.0 + 0.08 * np.sin(5 * unit[..., 0]) * np.cos(4 * unit[..., 1]) + 0.04 * np.sin(9 * unit[..., 2])
    return unit * bump[..., None]


def field_side(instances: int) -> float:
    """The ground's side: growing with the square root of the count keeps the rocks'
    spacing, and so what a pixel sees, alike from one rock to ten thousand."""
    return SPACING * max(1.0, float(np.sqrt(instances)))


def build_field(instances: int, triangles: int, resolution: tuple[int, int], seed: int = 0):
    """A new bpy scene: the rock as one mesh, placed ``instances`` times as collection
    instances (random rotation, scale 0.6-1.4) over a ground plane of ``field_side``,
    seen from above its near edge looking at its middle, AO distance one rock radius.
    A single rock stands at the middle."""
    from gi_layers.blender import scenes  # bpy only here: the rock above is for numpy scenes too

    rng = np.random.default_rng(seed)
    scene = scenes.empty_file()
    scenes.set_resolution(scene, *resolution)
    side = field_side(instances)
    tris = rock(triangles)
    mesh = scenes.mesh_from_arrays("Rock", tris.reshape(-1, 3), np.arange(tris.shape[0] * 3).reshape(-1, 3))
    source = scenes.instance_source(scenes.link(scene, "Rock", mesh), "Rocks")
    for k in range(instances):
        location = (0.0, 0.0, 0.3) if instances == 1 else (rng.uniform(-side / 2, side / 2),
                                                           rng.uniform(-side / 2, side / 2), 0.3)
        s = rng.uniform(0.6, 1.4)
        scenes.instance_of(scene, f"Rock{k}", source, location, tuple(rng.uniform(0, 2 * np.pi, 3)), (s, s, s))
    scenes.link(scene, "Ground", scenes.grid_mesh("Ground", 1, 1, (2 * side, 2 * side)))
    eye = (0.0, -(0.5 * side + 6.0), 0.3 * side + 4.0)
    scenes.add_camera(scene, eye, (0.0, 0.0, 0.0), lens=35.0, clip_start=0.1, clip_end=10 * side)
    scene.world.light_settings.distance = AO_DISTANCE
    return scene
