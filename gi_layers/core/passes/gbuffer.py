"""G-buffer: view-space shading normals and planar depth on Blender's exact camera.

Every screen-space and ray-traced pass starts from these two textures. A rasterised
G-buffer also records which triangle it drew at each pixel (the scene instance and the
triangle's index in its mesh), so the ray passes find each pixel's camera hit with one
intersection test instead of a walk through the grid (``raytrace/drawn.py``). Each unique
mesh is uploaded once and drawn for all its instances in one instanced call. The
``depth`` and ``normal`` layers are separate passes that read one attachment each, so
asking for only one of them reads back only that one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import gl
from ..gl_objects import GLObjects
from ..camera import PixelWindow
from ..graph import Frame, LayerSpec, Pass
from ..params import Param, PassSettings
from ..readback import gbuffer_pixels, place_in_output
from ..scene import VISIBLE_CAMERA
from .mesh_uploads import UPLOADS, MeshUpload

BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in its Depth pass where no surface is hit

# Per-instance attributes: object->view (16), normal matrix (9), winding sign (1), the
# scene's instance index (int32 bits).
INSTANCE_FORMAT = "4f 4f 4f 4f 3f 3f 3f 1f 1i /i"
INSTANCE_ATTRIBUTES = (
    "in_model_view_0", "in_model_view_1", "in_model_view_2", "in_model_view_3",
    "in_normal_matrix_0", "in_normal_matrix_1", "in_normal_matrix_2", "in_winding", "in_scene_instance",
)


def instance_records(instance_to_camera: np.ndarray) -> np.ndarray:
    """Pack float64 object->view matrices into the float32 per-instance layout.

    The normal matrix is the inverse transpose of the 3x3 part, computed in float64;
    singular instances (a zero scale) are returned as a mask to leave out. The last
    column holds each record's row index (the scene's instance) as int32 bits.
    """
    m = np.asarray(instance_to_camera, dtype=np.float64)
    linear = m[:, :3, :3]
    det = np.linalg.det(linear)
    usable = np.isfinite(det) & (np.abs(det) > 0)
    normal = np.zeros_like(linear)
    if usable.any():
        normal[usable] = np.transpose(np.linalg.inv(linear[usable]), (0, 2, 1))
    records = np.empty((m.shape[0], 27), dtype=np.float32)
    # GLSL mat4(c0, c1, c2, c3) takes columns: store the transpose row-major.
    records[:, 0:16] = np.transpose(m, (0, 2, 1)).reshape(-1, 16)
    records[:, 16:25] = np.transpose(normal, (0, 2, 1)).reshape(-1, 9)
    records[:, 25] = np.sign(det)
    records[:, 26] = np.arange(m.shape[0], dtype=np.int32).view(np.float32)
    return records, usable


@dataclass(frozen=True)
class GBuffer:
    """View-space shading normals (RGBA32F, xyz) and planar depth (R32F, 0 where no
    surface is hit) of ``size`` pixels, and the framebuffer that draws them. A
    rasterised one also has ``drawn`` (RG32UI): the scene instance + 1 (0 where nothing
    was drawn) and the index of the triangle in its mesh.

    ``window`` is the rectangle of the frame's pixels it covers, at the frame's
    resolution; None for the camera's rendered window. A guard-band G-buffer
    (``guard_band.py``) covers more than that window, so the screen-space passes read
    the camera through ``ao_common.camera_uniforms`` with the G-buffer's own window.
    """

    normal: object
    depth: object
    fbo: object
    size: tuple[int, int]
    window: PixelWindow | None = None
    drawn: object | None = None

    @classmethod
    def create(cls, owner: GLObjects, size: tuple[int, int], zbuffer=None, window: PixelWindow | None = None,
               record_triangles: bool = False) -> GBuffer:
        """Empty attachments, owned by ``owner``; ``zbuffer`` a depth attachment for
        rasterising (a downsampled G-buffer, drawn full-screen, needs none);
        ``record_triangles`` adds ``drawn``."""
        normal, depth = owner.texture(size, 4), owner.texture(size, 1)
        if not record_triangles:
            return cls(normal, depth, owner.framebuffer([normal, depth], zbuffer), size, window)
        drawn = owner.texture(size, 2, dtype="u4")
        return cls(normal, depth, owner.framebuffer([normal, depth, drawn], zbuffer), size, window, drawn)


@dataclass(frozen=True)
class GBufferSettings(PassSettings):
    guard_band: float


class GBufferPass(Pass):
    name = "gbuffer"
    makes = ("gbuffer",)
    parameters = {
        "guard_band": Param(
            0.25, 0.0, 0.5,
            "screen-space AO: largest margin drawn beyond each side of the frame, as a fraction of its width/height; "
            "the margin used is the AO distance's reach past that side (0: off)"),
    }
    Settings = GBufferSettings

    def run(self, frame: Frame) -> None:
        window = frame.scene.camera.window()
        size = (window.width, window.height)
        # Imported here: the traced G-buffer builds on the ray-traced passes, which
        # build on this module.
        from . import traced_gbuffer

        if traced_gbuffer.trace_if_worth_it(frame, size):
            return
        uploads = []
        try:
            frame.resources["gbuffer"] = rasterise(frame, window, uploads, record_triangles=True)
        finally:
            frame.notes["meshes_uploaded"], frame.notes["meshes_reused"] = UPLOADS.keep_only(uploads)


def rasterise(frame: Frame, window: PixelWindow, uploads: list, record_triangles: bool = False) -> GBuffer:
    """The scene's G-buffer over ``window`` (any rectangle of the frame's pixel grid,
    also one reaching beyond the frame), its meshes' uploads appended to ``uploads``;
    with ``drawn`` when ``record_triangles`` (the frame's own, for camera rays)."""
    ctx = gl.context()
    scene = frame.scene
    camera = scene.camera
    size = (window.width, window.height)
    zbuffer = frame.gpu.own(ctx.depth_texture(size))
    own_window = None if window == camera.window() else window
    gbuffer = GBuffer.create(frame.gpu, size, zbuffer, own_window, record_triangles)

    prog = gl.program("common/gbuffer.vert", "common/gbuffer.frag")
    prog["u_projection"].write(camera.projection_matrix(window).T.astype("f4").tobytes())
    prog["u_orthographic"].value = camera.projection == "ORTHO"
    # The depth test's logarithmic depth (common/gbuffer.frag), scaled in float64.
    prog["u_near"].value = camera.clip_start
    prog["u_inv_log_range"].value = 1.0 / np.log(camera.clip_end / camera.clip_start)

    gbuffer.fbo.use()
    ctx.viewport = (0, 0, *size)
    gbuffer.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.disable(ctx.CULL_FACE)
    ctx.enable(ctx.DEPTH_TEST)
    records, usable = instance_records(scene.instance_to_camera)
    # Hidden from the camera, an object may still cast AO and shadows (ray passes see it).
    camera_visible = (np.ones(usable.shape, bool) if scene.instance_visibility is None
                      else (scene.instance_visibility & VISIBLE_CAMERA) != 0)
    singular = int((~usable).sum())
    if singular:
        frame.notes["singular_instances_skipped"] = singular
    try:
        for mesh_index, mesh in enumerate(scene.meshes):
            chosen = (scene.instance_mesh == mesh_index) & usable & camera_visible
            if mesh.triangle_count == 0 or not chosen.any():
                continue
            upload = UPLOADS.get(ctx, mesh)
            uploads.append(upload)
            _draw(ctx, prog, upload, records[chosen])
    finally:
        ctx.disable(ctx.DEPTH_TEST)
    return gbuffer


def _draw(ctx, prog, upload: MeshUpload, records: np.ndarray) -> None:
    with GLObjects() as scratch:
        instances = scratch.own(ctx.buffer(np.ascontiguousarray(records)))
        vao = scratch.own(ctx.vertex_array(
            prog,
            [
                (upload.triangles, "1i", "in_corner"),
                (instances, INSTANCE_FORMAT, *INSTANCE_ATTRIBUTES),
            ],
        ))
        for unit, (name, texture) in enumerate((("u_vertex_positions", upload.positions),
                                                ("u_corner_vertices", upload.corner_vertices),
                                                ("u_corner_normals", upload.corner_normals))):
            texture.use(location=unit)
            prog[name].value = unit
        vao.render(ctx.TRIANGLES, instances=records.shape[0])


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
