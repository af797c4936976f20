"""Small scenes built directly as arrays, for testing the core without Blender."""

import numpy as np

from gi_layers.core.camera import Camera
from gi_layers.core.scene import SceneArrays, build_mesh


def quad(size=1.0, normal=(0.0, 0.0, 1.0)):
    """A square in the object's XY plane, counter-clockwise seen from +Z."""
    h = size / 2
    return planar_quad("quad", [[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], normal)


def planar_quad(name, corners, normal):
    """A quad from four corners, counter-clockwise seen from the side ``normal`` points to."""
    v = np.asarray(corners, dtype=np.float64)
    n = np.tile(np.asarray(normal, dtype=np.float64), (4, 1))
    return build_mesh(name, v, np.arange(4), n, np.array([[0, 1, 2], [0, 2, 3]]))


def aligned_box(name, low, high):
    """An axis-aligned box with flat (per-face) normals, faces counter-clockwise from outside."""
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    vertices, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = (axis + 1) % 3, (axis + 2) % 3
            if sign < 0:
                u, v = v, u  # keep the winding counter-clockwise seen from outside
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                corner = np.where(sign > 0, hi, lo).copy()
                corner[u] = (lo, hi)[a][u]
                corner[v] = (lo, hi)[b][v]
                vertices.append(corner)
            normal = np.zeros(3)
            normal[axis] = sign
            normals += [normal] * 4
    triangles = np.array([[4 * f, 4 * f + 1, 4 * f + 2] for f in range(6)] + [[4 * f, 4 * f + 2, 4 * f + 3] for f in range(6)])
    return build_mesh(name, np.array(vertices), np.arange(24), np.array(normals), triangles)


def box(size=1.0):
    """A closed cube centred on the origin."""
    h = size / 2
    return aligned_box("box", (-h, -h, -h), (h, h, h))


def translation(x=0.0, y=0.0, z=0.0):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def scale(x, y, z):
    return np.diag([x, y, z, 1.0])


def rotation_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def scene_of(meshes_and_matrices, camera=None, **camera_settings):
    camera = camera or Camera(**{"resolution": (64, 48), **camera_settings})
    meshes = []
    index = {}
    instance_mesh, matrices = [], []
    for mesh, matrix in meshes_and_matrices:
        if id(mesh) not in index:
            index[id(mesh)] = len(meshes)
            meshes.append(mesh)
        instance_mesh.append(index[id(mesh)])
        matrices.append(matrix)
    return SceneArrays(camera, meshes, instance_mesh, np.array(matrices).reshape(-1, 4, 4))


def rectangle(name, x0, x1, half_height):
    """A +Z-facing rectangle from x0 to x1, of half height ``half_height``."""
    return planar_quad(name, [[x0, -half_height, 0], [x1, -half_height, 0], [x1, half_height, 0], [x0, half_height, 0]],
                       (0, 0, 1.0))


def step_edge(**camera):
    """Left half of the frame: a plane at depth 4; right half: a plane at depth 40."""
    near = rectangle("near", -5, 0, 5)
    far = rectangle("far", 0, 50, 50)
    return scene_of([(near, translation(z=-4)), (far, translation(z=-40))],
                    **{"resolution": (64, 32), "clip_end": 100.0, **camera})


def geodesic_sphere(radius, subdivisions, centre):
    """A closed sphere of 8 * 4**subdivisions near-equal triangles: an octahedron's faces
    split in four, again and again, pushed onto the sphere."""
    e = np.eye(3)
    tris = np.array([[sx * e[0], sy * e[1], sz * e[2]][:: 1 if sx * sy * sz > 0 else -1]
                     for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)])
    for _ in range(subdivisions):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tris / np.linalg.norm(tris, axis=-1, keepdims=True) * radius + centre
