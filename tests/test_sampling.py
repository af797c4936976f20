"""The ray passes' sample points (``common/sampling.glsl``: Owen-scrambled Sobol).

The properties the estimators rely on, checked on the shader's own output: every
power-of-two prefix of a pixel's points is a (0, m, 2)-net (one point in each
elementary interval of area 2^-m, which is what stratifies the hemisphere), and each
scrambled set is a random one, uniform over the square, independent across seeds. A
wrong generator matrix, a scramble that is not nested, or an index shuffle that breaks
prefixes fails the first; a scramble left out (every pixel the same points) fails the
second.
"""

import numpy as np

from gi_layers.core import gl

POINTS = 64
SEEDS = 512

FRAGMENT = """#version 410 core
{sampling}
out vec2 out_point;
void main() {{
    ivec2 texel = ivec2(gl_FragCoord.xy);
    out_point = sobol_owen_2d(uint(texel.x), pcg3d(uvec3(uint(texel.y), 7u, 11u)));
}}
"""


def sample_points() -> np.ndarray:
    """(SEEDS, POINTS, 2): row s holds points 0..POINTS-1 of the set of seed s."""
    with gl.current() as ctx:
        prog = ctx.program(vertex_shader=gl.shader_source("common/fullscreen.vert"),
                           fragment_shader=FRAGMENT.format(sampling=gl.shader_source("common/sampling.glsl")))
        tex = ctx.texture((POINTS, SEEDS), 2, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[tex])
        vao = ctx.vertex_array(prog, [])
        try:
            fbo.use()
            ctx.viewport = (0, 0, POINTS, SEEDS)
            vao.render(ctx.TRIANGLES, vertices=3)
            return np.frombuffer(tex.read(), np.float32).reshape(SEEDS, POINTS, 2).astype(np.float64)
        finally:
            for obj in (vao, fbo, tex, prog):
                obj.release()


def test_every_power_of_two_prefix_is_a_0m2_net():
    points = sample_points()
    assert ((points >= 0.0) & (points < 1.0)).all()
    for m in range(1, 7):
        prefix = points[:, : 1 << m]
        for a in range(m + 1):
            cells = np.floor(prefix[..., 0] * (1 << a)) * (1 << (m - a)) + np.floor(prefix[..., 1] * (1 << (m - a)))
            distinct = np.array([np.unique(row).size for row in cells])
            assert (distinct == 1 << m).all(), f"first {1 << m} points: not one per {1 << a}x{1 << (m - a)} interval"


def test_scrambled_sets_are_uniform_and_independent():
    points = sample_points()
    # Point 0 of each set: uniform over 16 cells (chi-square, 15 degrees of freedom;
    # 40 is beyond its 99.95th percentile).
    first = points[:, 0]
    cells = (np.floor(first[:, 0] * 4) * 4 + np.floor(first[:, 1] * 4)).astype(int)
    counts = np.bincount(cells, minlength=16)
    expected = SEEDS / 16
    assert ((counts - expected) ** 2 / expected).sum() < 40.0
    # Different seeds give different sets, uncorrelated point by point: the correlation
    # of two seeds' coordinates over all points is within 5 standard errors of 0.
    a, b = points[0::2].reshape(-1, 2), points[1::2].reshape(-1, 2)
    assert not np.allclose(a, b)
    for axis in (0, 1):
        r = np.corrcoef(a[:, axis], b[:, axis])[0, 1]
        assert abs(r) < 5.0 / np.sqrt(a.shape[0])
