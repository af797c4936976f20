"""The margin of a denoised UV bake. It is not traced (the tiles locate margin texels
but give them no rays): it is filled afterwards from the denoised island texels, as the
user's margin type prescribes, so the margin carries its island's denoised values
rather than noise of its own.
"""

from __future__ import annotations

import numpy as np

from .guides import UVGuides


def fill_margin(out: np.ndarray, kind: np.ndarray, guides: UVGuides, texel_island: np.ndarray,
                island: np.ndarray) -> dict:
    """Margin texels from denoised island texels, in place: each takes the island texel
    (of the island its locator point lies on) nearest to that point: for an extend
    margin the island's nearest border texel, as Blender extends it; for an
    adjacent-faces margin the texel of the neighbouring island where the margin's
    unfolded point lies, a denoised estimate of the surface across the edge. Those with
    no such texel within two texels are grown from their filled neighbours; any still
    left (a margin reaching in from an island outside the image, with no baked texel
    beside it) are marked unbaked in ``kind``, never left black as if baked. Returns
    the counts grown and unfilled."""
    counts = {"margin_grown": 0, "margin_unfilled": 0}
    if not guides.margin_texels:
        return counts
    h, w = out.shape
    flat = out.reshape(-1)
    texels = np.concatenate(guides.margin_texels)
    if texels.size == 0:
        return counts
    points = np.concatenate(guides.margin_points).astype(np.float64)
    want = island[np.concatenate(guides.margin_triangles)]
    base = np.floor(points).astype(np.int64)
    best = np.full(texels.size, -1, np.int64)
    best_d = np.full(texels.size, np.inf)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            x, y = base[:, 0] + dx, base[:, 1] + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            at = np.where(ok, y * w + x, 0)
            ok &= (texel_island[at] == want) & (want >= 0)
            d = (x + 0.5 - points[:, 0]) ** 2 + (y + 0.5 - points[:, 1]) ** 2
            better = ok & (d < best_d)
            best[better], best_d[better] = at[better], d[better]
    found = best >= 0
    flat[texels[found]] = flat[best[found]]
    missing = texels[~found]
    filled = (kind.reshape(-1) == 1).copy()
    filled[texels[found]] = True
    grown = missing.size
    ring = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    while missing.size:
        total = np.zeros(missing.size)
        count = np.zeros(missing.size)
        my, mx = np.divmod(missing, w)
        for dy, dx in ring:
            x, y = mx + dx, my + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            at = np.where(ok, y * w + x, 0)
            ok &= filled[at]
            total += np.where(ok, flat[at], 0.0)
            count += ok
        now = count > 0
        if not now.any():
            break
        flat[missing[now]] = (total[now] / count[now]).astype(flat.dtype)
        filled[missing[now]] = True
        missing = missing[~now]
    kind.reshape(-1)[missing] = 0
    return {"margin_grown": grown - int(missing.size), "margin_unfilled": int(missing.size)}
