"""Every GL object has one owner: a frame frees what its passes made, a scratch block
what it made, so a render leaves nothing on the GPU but the caches meant to outlive it."""

import moderngl
import numpy as np
import pytest

from gi_layers.core.gl_objects import GLObjects
from gi_layers.core.passes import GRAPH
from gi_layers.core.render import render_layers
from gi_layers.core.scene import Light, Lights
from synthetic import box, quad, scene_of, translation

FACTORIES = ("texture", "texture3d", "depth_texture", "framebuffer", "buffer", "vertex_array")
# Every branch that makes GL objects: reduced resolutions, blur and upsampling (the bent
# normal's three channels too), the fast denoiser, shadow and reflection rays.
SETTINGS = {"preset": "low", "ao_gtao.resolution": 0.25, "ao_gtao.blur_radius": 2, "ao_hbao.blur_radius": 1,
            "ao_rt.denoise": "fast", "shadow_rt.denoise": "fast", "reflection_rt.denoise": "fast"}


def lit_box_on_floor():
    scene = scene_of([(quad(20.0), translation(z=-6)), (box(), translation(z=-5))], resolution=(48, 32))
    scene.lights = Lights.of([Light("POINT", position=(1.0, 1.0, -2.0), radius=0.2)])
    scene.world_color = (0.2, 0.3, 0.4)
    return scene


def _recording(factory, made: list):
    def record(ctx, *args, **kwargs):
        made.append(factory(ctx, *args, **kwargs))
        return made[-1]
    return record


def test_a_render_releases_every_gl_object_it_makes(monkeypatch):
    scene = lit_box_on_floor()
    layers = list(GRAPH.layer_specs)
    inputs = {"color": np.full((32, 48, 3), 0.5, np.float32)}
    render_layers(scene, layers, SETTINGS, inputs)  # fills what outlives a frame: programs, mesh uploads
    made = []
    for name in FACTORIES:
        monkeypatch.setattr(moderngl.Context, name, _recording(getattr(moderngl.Context, name), made))
    render_layers(scene, layers, SETTINGS, inputs)
    kept = [obj for obj in made if not isinstance(obj.mglo, moderngl.InvalidObject)]
    assert len(made) > 30 and not kept, f"{len(kept)} of {len(made)} GL objects outlived the frame: {kept}"


class _Named:
    def __init__(self, name, released):
        self.name, self.released = name, released

    def release(self):
        self.released.append(self.name)


def test_scratch_objects_are_released_newest_first_also_on_an_error():
    released = []
    with pytest.raises(RuntimeError), GLObjects() as scratch:
        scratch.own(_Named("texture", released))
        scratch.own(_Named("framebuffer", released))
        raise RuntimeError("a draw failed")
    assert released == ["framebuffer", "texture"]
    scratch.release()
    assert released == ["framebuffer", "texture"]  # released once
