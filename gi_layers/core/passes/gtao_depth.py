"""GTAO's depth prefilter: a MIP pyramid of the depth buffer that the horizon search
reads at a level matched to each sample's distance (XeGTAO's PrefilterDepths pass).

Why: a horizon sample far from its pixel stands for a stretch of the slice as long as
the gap to its neighbours, so reading one texel there aliases (a thin edge found by one
pixel and missed by the next), and scattered far reads defeat the texture cache. A
coarser level averages what lies between the samples and keeps far reads local.

What is stored is the quantity affine in screen position over a plane: 1 / depth under
perspective, depth orthographic. The mean of an affine function over a 2x2 block is its
value at the block's centre, so every level holds exact plane points at its texel
centres, and bilinear filtering at any level reconstructs a plane exactly: a flat floor
still never occludes itself. Across a depth step a coarser texel keeps only the far
side (``ao/gtao_depth_reduce.frag``, as XeGTAO's filter weighs towards the farthest
depth): a mean there would put a surface in mid-air in front of the far one, which
its far samples would find as a halo of occlusion round every silhouette. Background
is 0 (perspective: infinitely far) or ``BACKGROUND_DEPTH`` (orthographic: beyond any
radius).

The pyramid is padded by ``PAD`` texels on each side, filled by odd reflection about
the image's edge pixels (exact on planes), and rounded up to a multiple of the coarsest
texel, so a level-L texel covers exactly 2^L x 2^L pixels and a bilinear read in the
outer half pixel of the image still has four texels of a plane to interpolate.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import gl
from ..graph import Frame
from ..gl_objects import GLObjects
from ..gpu_layout import GTAO_DEPTH_MIPS
from .ao_common import camera_uniforms
from .gbuffer import GBuffer

PAD = 1 << (GTAO_DEPTH_MIPS - 1)  # one texel of the coarsest level
BACKGROUND_DEPTH = 1e15            # orthographic background: beyond any radius, squared still a float32
# A coarser level leaves out texels more than this many search radii in front of the
# farthest of their four (XeGTAO's filter: 0.75 R, fading over its last part).
STEP_DEPTH = 0.5
RESOURCE = "gtao:depth_mips"


@dataclass(frozen=True)
class DepthMips:
    """The pyramid's texture and how image pixels map into it: pixel q reads texture
    coordinate (q + origin) / size, at every level."""

    texture: object
    origin: tuple[float, float]
    size: tuple[float, float]

    def uniforms(self) -> dict:
        return {"u_mip_origin": self.origin, "u_mip_size": self.size}


def padded_size(size: tuple[int, int]) -> tuple[int, int]:
    block = 1 << (GTAO_DEPTH_MIPS - 1)
    return tuple(-(-(s + 2 * PAD) // block) * block for s in size)


def depth_mips(frame: Frame, full: GBuffer, radius: float) -> DepthMips:
    """The pyramid of ``full``'s depth (a full-resolution G-buffer: the frame's or its
    guard band's) for a search of ``radius``, made once per frame."""
    key = f"{RESOURCE}:{id(full)}:{radius!r}"  # both G-buffers live as long as the frame
    if key in frame.resources:
        return frame.resources[key]
    size = padded_size(full.size)
    ctx = gl.context()
    texture = frame.gpu.own(ctx.texture(size, 2, dtype="f4"))  # a and a^2
    texture.build_mipmaps(0, GTAO_DEPTH_MIPS - 1)  # allocates the levels, written below
    gl.fullscreen("ao/gtao_prefilter.frag", frame.gpu.framebuffer([texture]), {"u_depth": full.depth},
                  {**camera_uniforms(frame, full.size, full.window), "u_pad": PAD,
                   "u_background_depth": BACKGROUND_DEPTH})
    # A framebuffer draws into a texture's level 0 only, so each coarser level is drawn
    # into a texture of its own and copied into its level (CPU memory under llvmpipe).
    with GLObjects() as scratch:
        finer = texture
        for level in range(1, GTAO_DEPTH_MIPS):
            level_size = (size[0] >> level, size[1] >> level)
            target = scratch.target(level_size, components=2)
            gl.fullscreen("ao/gtao_depth_reduce.frag", target.fbo, {"u_finer": finer},
                          {**camera_uniforms(frame, full.size, full.window),
                           "u_step_depth": STEP_DEPTH * radius, "u_background_depth": BACKGROUND_DEPTH})
            texture.write(target.texture.read(), level=level)
            finer = target.texture
    texture.filter = (ctx.LINEAR_MIPMAP_NEAREST, ctx.LINEAR)
    texture.repeat_x = texture.repeat_y = False
    mips = DepthMips(texture, (float(PAD), float(PAD)), (float(size[0]), float(size[1])))
    frame.resources[key] = mips
    return mips
