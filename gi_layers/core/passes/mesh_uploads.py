"""The G-buffer's meshes on the GPU, kept from one frame to the next (``MeshUploads``):
frame-lifetime objects are the frame's, these outlive it."""

from __future__ import annotations

import numpy as np

from .. import gl
from ..errors import GILayersError
from ..scene import same_arrays


class MeshUpload:
    """One mesh's arrays on the GPU, with the arrays they were made from: the triangles'
    corners as a vertex buffer (drawn without an index buffer, so each triangle's three
    vertices are its own and can carry its index, ``common/gbuffer.vert``), what the
    corners and vertices hold as textures."""

    def __init__(self, ctx, mesh):
        self.source = mesh.arrays
        check_fits(mesh.name, max(mesh.vertex_positions.shape[0], mesh.corner_vertices.shape[0]))
        self.positions = row_major_texture(mesh.vertex_positions, 3)
        self.corner_vertices = row_major_texture(mesh.corner_vertices.reshape(-1, 1), 1, "i4")
        self.corner_normals = row_major_texture(mesh.corner_normals, 3)
        self.triangles = ctx.buffer(mesh.triangles)
        self.reused = False

    def holds(self, mesh) -> bool:
        return same_arrays(self.source, mesh)

    def release(self) -> None:
        for obj in (self.positions, self.corner_vertices, self.corner_normals, self.triangles):
            obj.release()


class MeshUploads:
    """The meshes drawn in the last frame, kept on the GPU for the next one.

    An animation re-extracts every frame, but most meshes do not change between
    frames (only transforms and the camera move): a mesh whose arrays equal last
    frame's (compared exactly, a memory compare, far cheaper than an upload on a real
    GPU) is drawn from the buffers already there. Only meshes drawn in the latest frame
    are kept, so the cache never holds more than one frame's geometry.
    """

    def __init__(self):
        self.entries: dict[str, MeshUpload] = {}
        gl.on_release(self.clear)

    def get(self, ctx, mesh) -> MeshUpload:
        entry = self.entries.get(mesh.name)
        if entry is not None and entry.holds(mesh):
            entry.reused = True
            return entry
        if entry is not None:
            entry.release()
        entry = self.entries[mesh.name] = MeshUpload(ctx, mesh)
        return entry

    def keep_only(self, drawn: list) -> tuple[int, int]:
        """Drop what this frame did not draw; returns (uploaded, reused) counts."""
        kept = {id(u) for u in drawn}
        for name in [n for n, u in self.entries.items() if id(u) not in kept]:
            self.entries.pop(name).release()
        reused = sum(1 for u in drawn if u.reused)
        for u in drawn:
            u.reused = False
        return len(drawn) - reused, reused

    def clear(self) -> None:
        for entry in self.entries.values():
            entry.release()
        self.entries.clear()


UPLOADS = MeshUploads()


ROW_MAJOR_TEXTURE_WIDTH = 16384  # texels per row: GL 4.1's least texture size, so 268M items fit


def check_fits(mesh_name: str, items: int) -> None:
    """One clear line, before anything is uploaded, for a mesh whose vertices or face
    corners are more than a row-major texture of this GPU holds."""
    most = ROW_MAJOR_TEXTURE_WIDTH * gl.context().info["GL_MAX_TEXTURE_SIZE"]
    if items > most:
        raise GILayersError(f"mesh {mesh_name!r} has {items:,} vertices or face corners, more than this GPU's "
                            f"textures hold ({most:,}): simplify it or split it into several objects")


def row_major_texture(values: np.ndarray, components: int, dtype: str = "f4"):
    """(N, components) per-vertex or per-corner values as a texture, row-major, padded
    to whole rows (the shader finds item i at (i % width, i / width))."""
    count = max(1, values.shape[0])
    width = min(count, ROW_MAJOR_TEXTURE_WIDTH)
    rows = -(-count // width)
    data = np.zeros((rows * width, components), dtype=np.dtype(dtype))
    data[: values.shape[0]] = values
    return gl.data_texture((width, rows), components, data.tobytes(), dtype)
