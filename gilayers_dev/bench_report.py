"""The bench's tables, plot and README block, from a run's JSON report (no bpy).

Kept apart from ``gilayers_dev/bench.py`` (which measures, in Blender) so that
``gilayers bench --tables-from FILE`` re-renders a saved run without starting Blender,
and its output is the tables alone.
"""

from __future__ import annotations

import itertools
import json
import statistics
from pathlib import Path

import numpy as np

from gi_layers.core.errors import GILayersError

from . import ROOT
from .figures import error_time_plot, pareto_front

README_BEGIN, README_END = "<!-- bench:begin -->", "<!-- bench:end -->"


def slope(xs, ys) -> float:
    """Exponent k of time ~ x^k: least squares on logarithms."""
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.maximum(np.asarray(ys, float), 1e-9))
    return float(np.polyfit(lx, ly, 1)[0]) if len(xs) > 1 else float("nan")


# Cycles' own rows: raw, and denoised by Open Image Denoise as Blender's Denoise node
# does (normal and albedo guides), each at the peer sample counts.
PEERS = ("cycles", "cycles + oidn")


def _order(rows):
    keys = list(dict.fromkeys((r["method"], r["point"]) for r in rows))
    return sorted(keys, key=lambda k: k[0] in PEERS)


# How far past its lowest measured MAE a peer's curve is followed, as a factor of time.
EXTRAPOLATION_LIMIT = 4.0


def time_at_mae(peer_rows, mae: float) -> tuple[float, bool] | None:
    """A peer's time at a given MAE and whether it was extrapolated. Walking its rows in
    order of time, the first pair whose MAEs bracket it, interpolated on log time
    against log MAE (error falls as a power of samples); near its reference's own noise,
    or after a denoiser, a peer's MAE need not fall with every step, so the first
    crossing is the honest one. Below the lowest MAE it reached, the power law of its
    last two rows is followed up to ``EXTRAPOLATION_LIMIT`` times its longest time;
    None beyond that or above its highest MAE."""
    points = sorted((r["frame_s"], r["mae"]) for r in peer_rows if r["mae"] > 0 and r["frame_s"] > 0)
    for (t0, m0), (t1, m1) in itertools.pairwise(points):
        if min(m0, m1) <= mae <= max(m0, m1):
            if m1 == m0:
                return t0, False
            f = (np.log(mae) - np.log(m0)) / (np.log(m1) - np.log(m0))
            return float(np.exp(np.log(t0) + f * (np.log(t1) - np.log(t0)))), False
    if len(points) >= 2 and mae < min(m for _, m in points):
        (t0, m0), (t1, m1) = points[-2:]
        if m1 < m0:
            t = float(np.exp(np.log(t1) + (np.log(mae) - np.log(m1)) / (np.log(m1) - np.log(m0)) * (np.log(t1) - np.log(t0))))
            if t <= EXTRAPOLATION_LIMIT * t1:
                return t, True
    return None


def equal_error_rows(rows) -> list[dict]:
    """For each of our points on each scene: the peers' time at its MAE over its own
    frame time (the speed-up at equal error), summarised over the scenes."""
    out = []
    for method, point in _order(rows):
        if method in PEERS:
            continue
        entry = {"method": method, "point": point}
        for peer in PEERS:
            ratios, extrapolated = [], 0
            for r in rows:
                if (r["method"], r["point"]) != (method, point):
                    continue
                found = time_at_mae([q for q in rows if q["method"] == peer and q["scene"] == r["scene"]], r["mae"])
                ratios.append(None if found is None else found[0] / r["frame_s"])
                extrapolated += bool(found and found[1])
            known = [x for x in ratios if x is not None]
            entry[peer] = {"median": statistics.median(known) if known else None,
                           "min": min(known) if known else None, "max": max(known) if known else None,
                           "scenes": len(known), "of": len(ratios), "extrapolated": extrapolated}
        if any(entry[peer]["scenes"] for peer in PEERS):
            out.append(entry)
    return out


def _ratio(cell: dict) -> str:
    if not cell["scenes"]:
        return "outside the peer's range"
    text = f"{cell['median']:,.1f}x ({cell['min']:,.1f}-{cell['max']:,.1f})"
    notes = [f"{cell['scenes']} of {cell['of']} scenes"] if cell["scenes"] < cell["of"] else []
    if cell.get("extrapolated"):
        notes.append(f"{cell['extrapolated']} extrapolated")
    return text + (", " + ", ".join(notes) if notes else "")


def summary_rows(rows) -> list[dict]:
    """Each method and point: errors averaged over the scenes, times their medians."""
    out = []
    for method, point in _order(rows):
        rs = [r for r in rows if r["method"] == method and r["point"] == point]
        out.append({"method": method, "point": point, "scenes": len(rs),
                    **{k: statistics.mean(r[k] for r in rs)
                       for k in ("mae", "bias", "rmse", "rmse_vs_truth", "p99", "share_over_0_1")},
                    "frame_s": statistics.median(r["frame_s"] for r in rs),
                    "ao_s": statistics.median(r["ao_s"] for r in rs)})
    return out


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:,.1f}" if seconds < 10 else f"{seconds * 1e3:,.0f}"


def _exponent_line(axis: str, what: str, timed: str, rs, key: str) -> str:
    cells = ", ".join(f"{r['x']:,}: {_ms(r[key])}" for r in rs)
    return f"| {axis} | {what} | {timed} | {cells} | {slope([r['x'] for r in rs], [r[key] for r in rs]):.2f} |"


def _mb(value) -> str:
    return "—" if value is None else f"{value:,.1f}"


def instance_table(rows) -> list[str]:
    """The instancing axis row by row: what was placed, what it cost in time and memory."""
    lines = ["| method | instances × triangles each | unique triangles | placed triangles | G-buffer | frame ms "
             "| grid GPU MB | RSS MB | mesh grids built / reused |", "|---|---|---:|---:|---|---:|---:|---:|---|"]
    for r in rows:
        grids = "—" if r["mesh_grids_built"] is None else f"{r['mesh_grids_built']} / {r['mesh_grids_reused']}"
        lines.append(f"| {r['method']} | {r['instances']:,} × {r['triangles_each']:,} | {r['unique_triangles']:,} "
                     f"| {r['total_triangles']:,} | {r['gbuffer_method']} | {_ms(r['frame_s'])} "
                     f"| {_mb(r['grid_gpu_mb'])} | {_mb(r['rss_mb'])} | {grids} |")
    return lines


def scaling_tables(scaling) -> list[str]:
    """Time against each axis with its fitted exponent (time ~ x^k), and the instancing
    axis' rows. Triangles and instances: the whole frame, since a ray-traced method's
    grid and a traced G-buffer are passes of their own; otherwise the method's own
    pass. Instances: one line per mesh size, so k is the cost of instances alone (0:
    they cost nothing; 1: each costs as much as the first)."""
    lines = ["| axis | what | timed | x: ms | exponent |", "|---|---|---|---|---:|"]
    for axis in dict.fromkeys(r["axis"] for r in scaling):
        of_axis = [r for r in scaling if r["axis"] == axis]
        for method in dict.fromkeys(r["method"] for r in of_axis):
            rs = [r for r in of_axis if r["method"] == method]
            if axis == "instances":
                for each in dict.fromkeys(r["triangles_each"] for r in rs):
                    lines.append(_exponent_line(axis, f"{method}, {each:,} triangles each", "frame",
                                                [r for r in rs if r["triangles_each"] == each], "frame_s"))
            else:
                lines.append(_exponent_line(axis, method, *(("frame", rs, "frame_s") if axis == "triangles"
                                                            else ("AO pass", rs, "ao_s"))))
        first = [r for r in of_axis if r["method"] == of_axis[0]["method"]]
        if axis in ("pixels", "triangles"):
            lines.append(_exponent_line(axis, "G-buffer", "pass", first, "gbuffer_s"))
        if axis == "triangles":
            lines.append(_exponent_line(axis, "extraction", "extract()", first, "extraction_s"))
    instances = [r for r in scaling if r["axis"] == "instances"]
    return lines + (["", *instance_table(instances)] if instances else [])


def markdown(report: dict) -> str:
    """The run's tables: the summary, the speed-up at equal error and the scenes (where
    scenes were measured), the scaling axes (where run), and every row."""
    rows, scaling = report["rows"], report.get("scaling") or []
    lines = results_lines(report) if rows else []
    if scaling:
        lines += ([""] if lines else []) + scaling_tables(scaling)
    if rows:
        lines += ["", *row_lines(rows)]
    return "\n".join(lines)


def results_lines(report: dict) -> list[str]:
    """Errors and times per method and point over the scenes, the speed-up at equal
    error against the peers, and the scenes' facts."""
    rows, scene_info = report["rows"], report["scenes"]
    summary = summary_rows(rows)
    fronts = set()  # (method, point) on its method's Pareto front of MAE against frame time
    for method in dict.fromkeys(s["method"] for s in summary):
        ss = [s for s in summary if s["method"] == method]
        fronts |= {(method, ss[i]["point"]) for i in pareto_front([(s["frame_s"], s["mae"]) for s in ss])}
    lines = ["| method | point | MAE | bias | RMSE | RMSE vs truth | p99 | >0.1 | frame ms | AO pass ms | Pareto |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|:-:|"]
    for s in summary:
        lines.append(f"| {s['method']} | {s['point']} | {s['mae']:.4f} | {s['bias']:+.4f} | {s['rmse']:.4f} | "
                     f"{s['rmse_vs_truth']:.4f} | {s['p99']:.3f} | {100 * s['share_over_0_1']:.1f}% | "
                     f"{_ms(s['frame_s'])} | {_ms(s['ao_s'])} | {'●' if (s['method'], s['point']) in fronts else ''} |")
    peers = [peer for peer in PEERS if any(r["method"] == peer for r in rows)]
    equal = equal_error_rows(rows) if peers else []
    if equal:
        lines += ["", "Speed-up at equal MAE, per scene (a peer's time at our MAE, interpolated between its sample "
                  "counts on log time against log MAE, or extrapolated along its last two counts' power law up to "
                  f"{EXTRAPOLATION_LIMIT:g}x its longest time, over our frame time): median (range over the scenes).", "",
                  "| method | point | " + " | ".join(f"vs {peer}" for peer in peers) + " |",
                  "|---|---|" + "---:|" * len(peers)]
        for e in equal:
            lines.append(f"| {e['method']} | {e['point']} | " + " | ".join(_ratio(e[peer]) for peer in peers) + " |")
    lines += ["", "| scene | triangles | AO distance | extraction ms | reference | reference noise (MAE) |",
              "|---|---:|---:|---:|---|---:|"]
    for s in scene_info:
        lines.append(f"| {s['scene']} | {s['triangles']:,} | {s['ao_distance']:.4g} | {_ms(s['extraction_s'])} | "
                     f"{s['reference_samples']} spp, {s['reference_seconds']:.1f} s | {s['reference_noise_mae']:.4f} |")
    return lines


def row_lines(rows) -> list[str]:
    """Every measured row: each scene, method and point."""
    lines = ["| scene | method | point | MAE | bias | RMSE | RMSE vs truth | p99 | >0.1 | frame ms | AO pass ms |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['method']} | {r['point']} | {r['mae']:.4f} | {r['bias']:+.4f} | "
                     f"{r['rmse']:.4f} | {r['rmse_vs_truth']:.4f} | {r['p99']:.3f} | {100 * r['share_over_0_1']:.1f}% | "
                     f"{_ms(r['frame_s'])} | {_ms(r['ao_s'])} |")
    return lines


def machine_line(report: dict) -> str:
    m = report["machine"]
    return (f"{m['cores']}-core {m['cpu']}, {m['gl']['GL_RENDERER']} ({m['gl']['GL_VERSION']}), "
            f"Blender {m['blender']}, {report['date']}")


def plot(report: dict) -> np.ndarray:
    series = {}
    for s in summary_rows(report["rows"]):
        series.setdefault(s["method"], []).append((s["frame_s"], s["mae"], s["point"]))
    w, h = report["resolution"]
    note = f"{w}x{h}, mean MAE over\n{len(report['scenes'])} scenes, median time\n{machine_line(report).split(',')[0]}"
    return error_time_plot(series, f"AO error against Cycles' reference vs time per frame ({w}x{h})", note=note)


def publish(report: dict, out_dir: Path) -> None:
    """The run's tables and figures into docs/measurements/, its summary into README."""
    docs = ROOT / "docs" / "measurements"
    docs.mkdir(parents=True, exist_ok=True)
    for name in ("error_time.png", "contact_sheet.png"):
        if (out_dir / name).exists():
            (docs / f"bench_{name}").write_bytes((out_dir / name).read_bytes())
    (docs / "bench.json").write_text(json.dumps(report, indent=1))
    w, h = report["resolution"]
    (docs / "bench.md").write_text(
        f"# AO methods against Cycles: `gilayers bench`\n\n{report['command']}\n\n"
        f"{w}x{h}. Machine: {machine_line(report)}.\n\n{markdown(report)}\n")
    parts = markdown(report).split("\n\n")
    # The summary table, and the speed-up at equal error where peers were measured.
    summary = "\n\n".join(parts[:3] if parts[1].startswith("Speed-up") else parts[:1])
    block = (f"{README_BEGIN}\nMeasured with `{report['command']}` at {w}x{h} on {machine_line(report)}; "
             f"errors are means over the {len(report['scenes'])} scenes, times medians (frame: every pass with GL "
             f"work finished, read-back included; Cycles: its render time). Full tables, per scene and scaling: "
             f"[docs/measurements/bench.md](docs/measurements/bench.md).\n\n{summary}\n\n"
             f"![error against time](docs/measurements/bench_error_time.png)\n\n"
             f"![AO and error maps](docs/measurements/bench_contact_sheet.png)\n{README_END}")
    readme = ROOT / "README.md"
    text = readme.read_text()
    if README_BEGIN in text and README_END in text:
        start, end = text.index(README_BEGIN), text.index(README_END) + len(README_END)
        text = text[:start] + block + text[end:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    readme.write_text(text)



def tables_from(path: Path, publish_too: bool) -> int:
    """``gilayers bench --tables-from``: print a saved run's tables (and publish them)."""
    if not path.is_file():
        raise GILayersError(f"{path} does not exist")
    report = json.loads(path.read_text())
    print(markdown(report))
    if publish_too:
        publish(report, path.parent)
    return 0
