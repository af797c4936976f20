"""Baking ray-traced AO into a UV layout (an image) or onto vertices (a colour attribute).

No bpy here: ``gi_layers/blender/bake.py`` reads the scene and the baked objects' UVs and
hands this package a ``SceneArrays`` in a bake frame (``frame``) and one ``BakeMesh`` per
object (``mesh``). The modules, in the order a bake uses them:

- ``frame``, ``mesh``: the bake frame and the baked objects placed in it;
- ``topology``: neighbours across edges, island borders, UV islands, the mesh graph;
- ``upload``: the baked triangles and the scene's grid on the GPU;
- ``sampling``: sub-texel passes, neighbourhood points, seeds;
- ``uv``: the UV bake, in steps: ``uv_layout``, ``coverage``, ``uv_tiles`` (drawn
  with ``drawing``), then with denoising ``guides``, ``uv_denoise`` and ``margin``;
- ``vertex``: the vertex bake, smoothed by ``vertex_denoise`` when denoising;
- ``denoise_settings``: the denoise modes and limits both bakes accept;
- ``steps``: a bake's generator stepped under GI Layers' GL context, or run to the end;
- ``image``: the UV bake written to EXR or PNG.

The names callers need are re-exported here.
"""

from .coverage import SHARED_TEXELS_LIMIT
from .denoise_settings import check_denoise
from .errors import BakeError
from .frame import frame_of, in_frame
from .image import check_image_path, write_image
from .mesh import BakeMesh, bake_mesh
from .steps import BakeCancelled, run
from .uv import UVBakeResult, bake_uv, iter_bake_uv
from .vertex import VertexBakeResult, bake_vertices, iter_bake_vertices

__all__ = [
    "SHARED_TEXELS_LIMIT", "BakeCancelled", "BakeError", "BakeMesh", "UVBakeResult", "VertexBakeResult",
    "bake_mesh", "bake_uv", "bake_vertices", "check_denoise", "check_image_path", "frame_of", "in_frame",
    "iter_bake_uv", "iter_bake_vertices", "run", "write_image",
]
