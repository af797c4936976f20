"""The G-buffer by ray tracing, for scenes whose copies hold far more triangles than
the frame has pixels.

Rasterising draws every triangle of every instance: a field of 10,000 copies of a
131k-triangle rock is 1.3 billion triangles, which llvmpipe draws in 133 s for one
1080p frame (README, instancing), while one camera ray per pixel through the grid that
keeps the rock once costs about a second. So when the meshes the grid keeps in object
space (``raytrace/instances.py``) would have the rasteriser draw more than
``TRACED_TRIANGLES_PER_PIXEL`` triangles per pixel, the G-buffer is traced instead
(``raytrace/gbuffer.frag``): the same planar depth and Cycles' shading normal at the
same pixel centres, and with them the surface samples the ray-traced layers start
from. No visible points are known yet, so the grid built here spans the whole scene;
the grid and surfaces passes take over what it made rather than make it again.
"""

from __future__ import annotations

from .. import gl
from ..graph import Frame
from ..raytrace.ao import SurfaceSamples
from ..raytrace.gpu import GridTextures
from ..raytrace.instances import build_scene_grid, instanced_meshes
from ..scene import VISIBLE_CAMERA
from .ao_common import camera_uniforms
from .gbuffer import GBuffer
from .raytrace import GridPass

# A traced G-buffer pixel (a camera ray) costs about as much as rasterising this many
# triangles, on llvmpipe as on GPUs (measured on llvmpipe: about 100 ns a triangle, 0.5
# to 1.5 us a camera ray), with room for the grid's build.
TRACED_TRIANGLES_PER_PIXEL = 16


def rasterised_instanced_triangles(frame: Frame) -> int:
    """Triangles the rasteriser would draw for the camera-visible copies of the meshes
    placed many times that the grid keeps once in object space. A large mesh placed
    once, which the grid may keep in object space too, is drawn once either way: it
    leaves the rasteriser its job."""
    scene = frame.scene
    kept = instanced_meshes(scene, None, GridPass.settings(frame).instancing)
    total = 0
    for index, placed in kept.items():
        if placed.size < 2:
            continue
        if scene.instance_visibility is not None:
            placed = placed[(scene.instance_visibility[placed] & VISIBLE_CAMERA) != 0]
        total += int(placed.size) * scene.meshes[index].triangle_count
    return total


def trace_if_worth_it(frame: Frame, size: tuple[int, int]) -> bool:
    """Make the frame's G-buffer by tracing when that is cheaper than rasterising it;
    False when it is not (the caller rasterises)."""
    avoided = rasterised_instanced_triangles(frame)
    if avoided <= TRACED_TRIANGLES_PER_PIXEL * size[0] * size[1]:
        return False
    trace_gbuffer(frame, frame.resources.setdefault("gbuffer", GBuffer.create(frame.gpu, size)))
    frame.notes["gbuffer"] = {"method": "traced", "rasterised_triangles_avoided": avoided}
    return True


def trace_gbuffer(frame: Frame, gbuffer: GBuffer) -> None:
    """Fill ``gbuffer`` by camera rays through a grid over the whole scene, which is left
    in ``frame.resources["scene_grid"]`` for the grid pass, as the surfaces they hit are
    in ``frame.resources["traced_surfaces"]`` for the surfaces pass."""
    settings = GridPass.settings(frame)
    grid, instances = build_scene_grid(frame.scene, None, settings.density, settings.memory_mb, settings.instancing)
    frame.notes["grid"] = {**grid.statistics(), **instances.statistics()}
    textures = frame.resources["scene_grid"] = frame.gpu.own(
        GridTextures.upload(grid, with_normals=True, instances=instances))
    camera = frame.scene.camera
    surfaces = frame.resources["traced_surfaces"] = SurfaceSamples.create(frame.gpu, gbuffer.size, camera_hits=True)
    both = frame.gpu.framebuffer([gbuffer.normal, gbuffer.depth, *surfaces.textures.values(), surfaces.hits])
    gl.fullscreen("raytrace/gbuffer.frag", both, textures.textures(),
                  {**textures.uniforms(), **camera_uniforms(frame, gbuffer.size),
                   "u_clip": (float(camera.clip_start), float(camera.clip_end))})
