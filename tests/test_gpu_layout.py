"""The numbers Python and GLSL share reach every shader from ``gpu_layout`` alone."""

import re
import shutil

import numpy as np
import pytest

from gi_layers.core import gl, gpu_layout
from gi_layers.core.raytrace import lights
from gi_layers.core.scene import VISIBLE_GLOSSY

PROGRAMS = sorted(p.relative_to(gl.SHADER_DIR).as_posix() for p in gl.SHADER_DIR.rglob("*")
                  if p.suffix in (".frag", ".vert"))
ALL_GLSL = "\n".join(p.read_text() for p in gl.SHADER_DIR.rglob("*") if p.suffix in (".glsl", ".frag", ".vert"))


@pytest.mark.parametrize("name", PROGRAMS)
def test_every_program_starts_with_the_version_and_then_every_define(name):
    lines = gl.program_source(name).splitlines()
    assert lines[0].startswith("#version")
    defines = dict(line.split(maxsplit=2)[1:] for line in lines[1:1 + len(gpu_layout.SHADER_DEFINES)])
    assert defines == gpu_layout.SHADER_DEFINES


def test_every_define_is_read_by_some_shader():
    unused = [name for name in gpu_layout.SHADER_DEFINES if not re.search(rf"\b{name}\b", ALL_GLSL)]
    assert not unused


def test_a_shader_that_defines_a_shared_number_itself_is_refused(tmp_path, monkeypatch):
    (tmp_path / "own.frag").write_text(f"#version 410 core\n#define GRID_TRI_ROW_BITS {gpu_layout.TRI_ROW_BITS}\n")
    monkeypatch.setattr(gl, "SHADER_DIR", tmp_path)
    with pytest.raises(ValueError, match="own.frag:2: GRID_TRI_ROW_BITS is defined in gpu_layout.py"):
        gl.program_source("own.frag")


def test_the_gpu_reads_the_values_python_writes(tmp_path, monkeypatch):
    shutil.copytree(gl.SHADER_DIR / "common", tmp_path / "common")
    (tmp_path / "layout_probe.frag").write_text(
        "#version 410 core\n"
        "layout(location = 0) out uvec4 out_values;\n"
        "void main() { out_values = uvec4(NO_TRIANGLE, RAY_VISIBLE_GLOSSY, uint(LIGHT_AREA), "
        "uint(LIGHT_TEXELS << GRID_TRI_ROW_BITS)); }\n")
    monkeypatch.setattr(gl, "SHADER_DIR", tmp_path)
    with gl.current() as ctx:
        out = ctx.texture((1, 1), 4, dtype="u4")
        fbo = ctx.framebuffer(color_attachments=[out])
        try:
            gl.fullscreen("layout_probe.frag", fbo)
            values = np.frombuffer(out.read(), np.uint32)
        finally:
            fbo.release()
            out.release()
    expected = [gpu_layout.NO_TRIANGLE, VISIBLE_GLOSSY, lights.AREA, gpu_layout.LIGHT_TEXELS << gpu_layout.TRI_ROW_BITS]
    np.testing.assert_array_equal(values, expected)


# OpenGL 4.1 core guarantees a fragment shader 16 texture units
# (GL_MAX_TEXTURE_IMAGE_UNITS), and Apple's drivers give exactly that: a program that
# samples more links on llvmpipe (32) and fails on a Mac.
FRAGMENT_SAMPLERS_GUARANTEED = 16
VERTEX_SHADER_OF = {"common/gbuffer.frag": "common/gbuffer.vert", "bake/locate.frag": "bake/locate.vert",
                    "bake/coverage.frag": "bake/locate.vert", "bake/seams.frag": "bake/seams.vert"}
FRAGMENT_PROGRAMS = [name for name in PROGRAMS if name.endswith(".frag")]


@pytest.mark.parametrize("name", FRAGMENT_PROGRAMS)
def test_no_program_samples_more_textures_than_every_gl_4_1_driver_has(name):
    source = gl.program_source(name)
    samplers = set(re.findall(r"^\s*uniform\s+[iu]?sampler\w+\s+(\w+)\s*;", source, re.MULTILINE))
    with gl.current():
        prog = gl.program(VERTEX_SHADER_OF.get(name, "common/fullscreen.vert"), name)
    active = sorted(s for s in samplers if s in prog)
    assert len(active) <= FRAGMENT_SAMPLERS_GUARANTEED, f"{name} samples {len(active)} textures: {active}"
