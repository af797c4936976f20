"""G-buffer: view-space shading normals and planar depth on Blender's exact camera.

Every screen-space and ray-traced pass starts from these two textures. Each unique
mesh is uploaded once and drawn for all its instances in one instanced call. The
``depth`` and ``normal`` layers are separate passes that read one attachment each, so
asking for only one of them reads back only that one.
"""

from __future__ import annotations

import numpy as np

from .. import gl
from ..graph import Frame, LayerSpec, Pass
from ..scene import VISIBLE_CAMERA

BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in its Depth pass where no surface is hit

# Per-instance attributes: object->view (16), normal matrix (9), winding sign (1).
INSTANCE_FORMAT = "4f 4f 4f 4f 3f 3f 3f 1f /i"
INSTANCE_ATTRIBUTES = (
    "in_model_view_0", "in_model_view_1", "in_model_view_2", "in_model_view_3",
    "in_normal_matrix_0", "in_normal_matrix_1", "in_normal_matrix_2", "in_winding",
)


def instance_records(instance_to_camera: np.ndarray) -> np.ndarray:
    """Pack float64 object->view matrices into the float32 per-instance layout.

    The normal matrix is the inverse transpose of the 3x3 part, computed in float64;
    singular instances (a zero scale) are returned as a mask to leave out.
    """
    m = np.asarray(instance_to_camera, dtype=np.float64)
    linear = m[:, :3, :3]
    det = np.linalg.det(linear)
    usable = np.isfinite(det) & (np.abs(det) > 0)
    normal = np.zeros_like(linear)
    if usable.any():
        normal[usable] = np.transpose(np.linalg.inv(linear[usable]), (0, 2, 1))
    records = np.empty((m.shape[0], 26), dtype=np.float32)
    # GLSL mat4(c0, c1, c2, c3) takes columns: store the transpose row-major.
    records[:, 0:16] = np.transpose(m, (0, 2, 1)).reshape(-1, 16)
    records[:, 16:25] = np.transpose(normal, (0, 2, 1)).reshape(-1, 9)
    records[:, 25] = np.sign(det)
    return records, usable


class GBufferPass(Pass):
    name = "gbuffer"
    makes = ("gbuffer",)

    def run(self, frame: Frame) -> None:
        ctx = gl.context()
        scene = frame.scene
        camera = scene.camera
        window = camera.window()
        size = (window.width, window.height)

        normal_tex = ctx.texture(size, 4, dtype="f4")
        depth_tex = ctx.texture(size, 1, dtype="f4")
        zbuffer = ctx.depth_texture(size)
        for tex in (normal_tex, depth_tex):
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
        fbo = ctx.framebuffer(color_attachments=[normal_tex, depth_tex], depth_attachment=zbuffer)
        frame.resources["gbuffer"] = {
            "normal": normal_tex, "depth": depth_tex, "zbuffer": zbuffer, "fbo": fbo, "size": size,
        }

        prog = gl.program("common/gbuffer.vert", "common/gbuffer.frag")
        prog["u_projection"].write(camera.projection_matrix(window).T.astype("f4").tobytes())
        prog["u_orthographic"].value = camera.projection == "ORTHO"
        # The depth test's logarithmic depth (common/gbuffer.frag), scaled in float64.
        prog["u_near"].value = camera.clip_start
        prog["u_inv_log_range"].value = 1.0 / np.log(camera.clip_end / camera.clip_start)

        fbo.use()
        ctx.viewport = (0, 0, *size)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(ctx.CULL_FACE)
        ctx.enable(ctx.DEPTH_TEST)
        records, usable = instance_records(scene.instance_to_camera)
        # Hidden from the camera, an object may still cast AO and shadows (ray passes see it).
        camera_visible = (np.ones(usable.shape, bool) if scene.instance_visibility is None
                          else (scene.instance_visibility & VISIBLE_CAMERA) != 0)
        singular = int((~usable).sum())
        if singular:
            frame.notes["singular_instances_skipped"] = singular
        drawn = []
        try:
            for mesh_index, mesh in enumerate(scene.meshes):
                chosen = (scene.instance_mesh == mesh_index) & usable & camera_visible
                if mesh.triangle_count == 0 or not chosen.any():
                    continue
                upload = UPLOADS.get(ctx, mesh)
                drawn.append(upload)
                self._draw(ctx, prog, upload, records[chosen])
        finally:
            ctx.disable(ctx.DEPTH_TEST)
            frame.notes["meshes_uploaded"], frame.notes["meshes_reused"] = UPLOADS.keep_only(drawn)

    @staticmethod
    def _draw(ctx, prog, upload: "MeshUpload", records: np.ndarray) -> None:
        instances = ctx.buffer(np.ascontiguousarray(records))
        vao = ctx.vertex_array(
            prog,
            [
                (upload.corner_vertices, "1i", "in_corner_vertex"),
                (upload.corner_normals, "3f", "in_normal"),
                (instances, INSTANCE_FORMAT, *INSTANCE_ATTRIBUTES),
            ],
            index_buffer=upload.triangles,
            index_element_size=4,
        )
        try:
            upload.positions.use(location=0)
            prog["u_vertex_positions"].value = 0
            vao.render(ctx.TRIANGLES, instances=records.shape[0])
        finally:
            vao.release()
            instances.release()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a is b or (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b))


class MeshUpload:
    """One mesh's arrays on the GPU, with the arrays they were made from."""

    def __init__(self, ctx, mesh):
        self.source = (mesh.vertex_positions, mesh.corner_vertices, mesh.corner_normals, mesh.triangles)
        self.positions = position_texture(ctx, mesh.vertex_positions)
        self.corner_vertices = ctx.buffer(mesh.corner_vertices)
        self.corner_normals = ctx.buffer(mesh.corner_normals)
        self.triangles = ctx.buffer(mesh.triangles)
        self.reused = False

    def holds(self, mesh) -> bool:
        return all(_same(a, b) for a, b in zip(self.source, (mesh.vertex_positions, mesh.corner_vertices,
                                                            mesh.corner_normals, mesh.triangles), strict=True))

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


POSITION_TEXTURE_WIDTH = 4096  # texels per row; 16384 rows reach 67M vertices


def position_texture(ctx, positions: np.ndarray):
    """Vertex positions as an RGB32F texture, row-major, padded to whole rows."""
    count = max(1, positions.shape[0])
    width = min(count, POSITION_TEXTURE_WIDTH)
    rows = -(-count // width)
    data = np.zeros((rows * width, 3), dtype=np.float32)
    data[: positions.shape[0]] = positions
    tex = ctx.texture((width, rows), 3, data.tobytes(), dtype="f4")
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


def read_texture(tex, components: int) -> np.ndarray:
    """Read a float texture as an image array: (H, W, C), row 0 at the top."""
    w, h = tex.size
    data = np.frombuffer(tex.read(), dtype=np.float32).reshape(h, w, components)
    return data[::-1]


def gbuffer_pixels(frame: Frame, attachment: str) -> np.ndarray:
    """The full-resolution G-buffer's ``depth`` (H, W, 1) or ``normal`` (H, W, 4) as an
    image array, read back from the GPU once per frame however many passes want it."""
    key = f"gbuffer:{attachment}:pixels"
    if key not in frame.resources:
        components = 4 if attachment == "normal" else 1
        frame.resources[key] = read_texture(frame.resources["gbuffer"][attachment], components)
    return frame.resources[key]


def place_in_output(frame: Frame, window_pixels: np.ndarray, background) -> np.ndarray:
    """Put the rendered window into the output image (the full frame when not cropping)."""
    camera = frame.scene.camera
    out_w, out_h = camera.output_size()
    win = camera.window()
    if (out_w, out_h) == (win.width, win.height):
        return np.ascontiguousarray(window_pixels)
    full = np.empty((out_h, out_w, window_pixels.shape[2]), dtype=np.float32)
    full[...] = background
    top = out_h - win.y1  # window rows counted from the top of the frame
    full[top:top + win.height, win.x0:win.x1] = window_pixels
    return full


class DepthLayerPass(Pass):
    """Planar view depth, as Cycles' Depth pass: 1e10 where nothing is hit."""

    name = "depth"
    needs = ("gbuffer",)
    makes = ("depth",)
    layers = (LayerSpec("depth", "Depth", ("Z",), "planar view depth; 1e10 for background, like Cycles' Depth pass"),)

    def run(self, frame: Frame) -> None:
        depth = gbuffer_pixels(frame, "depth")
        depth = np.where(depth > 0, depth, np.float32(BACKGROUND_DEPTH))
        frame.resources["depth"] = place_in_output(frame, depth, BACKGROUND_DEPTH)


class NormalLayerPass(Pass):
    """World-space shading normal, as Cycles' Normal pass: 0 where nothing is hit."""

    name = "normal"
    needs = ("gbuffer",)
    makes = ("normal",)
    layers = (LayerSpec("normal", "Normal", ("X", "Y", "Z"), "world-space shading normal; 0 for background, like Cycles' Normal pass"),)

    def run(self, frame: Frame) -> None:
        view = gbuffer_pixels(frame, "normal")
        rotation = frame.scene.camera.rotation_to_world().astype(np.float32)
        world = view[..., :3] @ rotation.T  # background: 0 in, 0 out
        frame.resources["normal"] = place_in_output(frame, world, 0.0)
