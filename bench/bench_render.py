"""Offscreen render speed of the head: backends, MSAA, per-frame vertex-update methods, views.

    .venv/bin/python bench/bench_render.py [--size 512] [--frames 60] [--json]

Each backend runs in its own subprocess (a process renders with one GL platform). Printed:
median milliseconds per frame for render + colour read-back of the head (static, MSAA on/off,
with depth read-back), for per-frame deformation by each method (update = new positions +
smooth normals uploaded; total = update + render), and for each standard view; ratios are
against "static, MSAA on" on EGL.

Update methods: ``buffer`` (glBufferSubData into the live vertex buffers, what HeadRenderer
does), ``rebuild`` (new pyrender Primitives sharing the materials), ``from_trimesh`` (a new
trimesh + ``pyrender.Mesh.from_trimesh`` per part, the naive way).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np


def format_table(rows: list[dict[str, Any]], *, baseline: str) -> str:
    """Rows with "case" and "ms" (and optional "update_ms", "note") -> an aligned text table
    with fps and the ratio of the baseline's ms to each row's ms (>1 = faster)."""
    base = next((r["ms"] for r in rows if r["case"] == baseline), None)
    width = max(len(r["case"]) for r in rows)
    lines = [f"{'case':<{width}}  {'update ms':>9}  {'total ms':>8}  {'fps':>6}  "
             f"{'vs ' + baseline:>{max(8, len(baseline) + 3)}}"]
    for r in rows:
        update = f"{r['update_ms']:9.2f}" if r.get("update_ms") is not None else f"{'':9}"
        ratio = f"{base / r['ms']:.2f}x" if base else "-"
        lines.append(f"{r['case']:<{width}}  {update}  {r['ms']:8.2f}  {1000.0 / r['ms']:6.1f}  "
                     f"{ratio:>{max(8, len(baseline) + 3)}}" + (f"  {r['note']}" if r.get("note")
                                                                  else ""))
    return "\n".join(lines)


def _load_head() -> tuple[Any, str]:
    try:
        from mpeg4face.assets.head import load_generic_head

        return load_generic_head(), "generic head"
    except (ImportError, ValueError, OSError):  # not there yet (InputError is a ValueError)
        pass
    import trimesh
    from mpeg4face.render.offscreen import Part

    sphere = trimesh.creation.icosphere(subdivisions=3)
    v = sphere.vertices * (75.0, 100.0, 90.0)

    class _Head:
        vertices = v
        faces = sphere.faces
        parts = (Part("skin", 0, len(v), 0, len(sphere.faces)),)
        uv = texture = None
        feature_points: dict = {}
        pivots: dict = {}

    return _Head(), "synthetic ellipsoid (assets.head not available)"


def _median_ms(fn, frames: int, warmup: int = 5) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def worker(backend: str, size: int, frames: int) -> list[dict[str, Any]]:
    """All measurements for one backend (call in a fresh process)."""
    import trimesh
    from mpeg4face.render.offscreen import HeadRenderer, VertexNormals, _part_material
    from mpeg4face.render.views import render_head_view_set

    head, head_name = _load_head()
    v0 = np.asarray(head.vertices, dtype=np.float64)
    n = len(v0)
    rows: list[dict[str, Any]] = []
    note = f"{head_name}: {n} vertices, {len(head.faces)} faces, {size}x{size}"

    def frames_of(i: int) -> np.ndarray:
        v = v0.copy()
        v[:, 2] += 2.0 * np.sin(v0[:, 1] / 15.0 + 0.3 * i)
        return v

    for msaa in (True, False):
        with HeadRenderer.from_head(head, width=size, height=size, backend=backend,
                                    msaa=msaa) as hr:
            label = "msaa" if msaa else "no-msaa"
            rows.append({"case": f"{backend} static {label}",
                         "ms": _median_ms(hr.render, frames), "note": note})
            note = ""
            if msaa:
                rows.append({"case": f"{backend} static {label} +depth",
                             "ms": _median_ms(lambda hr=hr: hr.render(depth=True), frames)})
            for method in ("buffer", "rebuild"):
                counter = iter(range(10**9))
                update_times: list[float] = []

                def step(hr=hr, method=method, counter=counter, update_times=update_times):
                    v = frames_of(next(counter))
                    start = time.perf_counter()
                    hr.set_vertices(v, method=method)
                    update_times.append((time.perf_counter() - start) * 1000.0)
                    hr.render()

                total = _median_ms(step, frames)
                rows.append({"case": f"{backend} deform {method} {label}", "ms": total,
                             "update_ms": statistics.median(update_times[5:])})
            # the naive way: a new trimesh and pyrender.Mesh.from_trimesh every frame
            pyrender = hr.renderer.pyrender
            scene = hr.renderer.make_scene(hr.camera)
            materials = [_part_material(pyrender, getattr(p, "color", None)) for p in hr.parts]
            normals = [VertexNormals(np.asarray(head.faces)[p.face_start:p.face_stop]
                                     - p.vertex_start, p.vertex_stop - p.vertex_start)
                       for p in hr.parts]
            state: dict[str, Any] = {"node": None, "i": 0}
            update_times = []

            def naive(hr=hr, scene=scene, state=state, update_times=update_times,
                      materials=materials, normals=normals, pyrender=pyrender):
                v = frames_of(state["i"])
                state["i"] += 1
                start = time.perf_counter()
                prims = []
                for part, material, vn in zip(hr.parts, materials, normals, strict=True):
                    pv = v[part.vertex_start:part.vertex_stop]
                    pf = np.asarray(head.faces)[part.face_start:part.face_stop] - part.vertex_start
                    mesh = trimesh.Trimesh(pv, pf, vertex_normals=vn(pv), process=False)
                    prims.extend(pyrender.Mesh.from_trimesh(mesh, material=material,
                                                            smooth=True).primitives)
                if state["node"] is not None:
                    scene.remove_node(state["node"])
                state["node"] = scene.add(pyrender.Mesh(primitives=prims))
                update_times.append((time.perf_counter() - start) * 1000.0)
                hr.renderer.render_scene(scene)

            rows.append({"case": f"{backend} deform from_trimesh {label}",
                         "ms": _median_ms(naive, frames),
                         "update_ms": statistics.median(update_times[5:])})
    # the standard views (one pass, colour + depth, MSAA on)
    per_view: dict[str, list[float]] = {}
    for _ in range(3):
        view_set = render_head_view_set(head, size=size, backend=backend)
        for name, ms in view_set.render_ms.items():
            per_view.setdefault(name, []).append(ms)
    for name, values in per_view.items():
        rows.append({"case": f"{backend} view {name} +depth", "ms": statistics.median(values)})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--backends", default="egl,osmesa")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        sys.stdout.write(json.dumps(worker(args.worker, args.size, args.frames)) + "\n")
        return 0
    rows: list[dict[str, Any]] = []
    for backend in args.backends.split(","):
        result = subprocess.run(
            [sys.executable, __file__, "--worker", backend, "--size", str(args.size),
             "--frames", str(args.frames)], capture_output=True, text=True)
        if result.returncode != 0:
            last = (result.stderr.strip().splitlines() or ["?"])[-1]
            sys.stderr.write(f"{backend}: failed: {last}\n")
            continue
        rows.extend(json.loads(result.stdout.strip().splitlines()[-1]))
    if not rows:
        return 1
    if args.json:
        sys.stdout.write(json.dumps(rows, indent=1) + "\n")
    else:
        baseline = next((r["case"] for r in rows if r["case"].endswith("static msaa")),
                        rows[0]["case"])
        sys.stdout.write(format_table(rows, baseline=baseline) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
