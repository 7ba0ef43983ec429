"""Window renders beside TinyRenderer: cost and pixels of each renderer on the same scenes.

The level's scenes are drawn with its looks (textures, colours, distractors, light, camera
jitter; shadows off, where the compositor is TinyRenderer itself); in each, the ball and the
arm move through a few states. Every state renders each case (the full frame, and windows
around the ball at the acquisition frame's scale and of a sensor of higher resolution, the
same camera at ``sensor_px``) with every method in a rotating order, so the methods share
the machine's load; the pixels are compared with TinyRenderer's full render of that state.

Methods: ``tiny`` (:func:`sim.render` / :func:`sim.render_window`, the baseline),
``compositor`` (:class:`sim.compositor.WindowRenderer`), ``light`` (the same with its moving
pass in a second client that holds only the ball and the arm, :mod:`sim.bench_light`), and
``egl`` (pybullet's eglRenderer
plugin, in a second world built and dressed the same way; on a machine without it or without
an EGL driver, e.g. Mesa's, it is left out with the reason).
"""

from __future__ import annotations

import dataclasses
import pkgutil
import time
from collections.abc import Callable

import numpy as np

from kinematics import CameraConfig, clamp_window, inverse
from sim._quiet import quiet_c_output
from sim.bench_light import LightClientRenderer
from sim.camera import Frame, LightConfig, render, render_window, window_projection
from sim.compositor import WindowRenderer
from sim.levels import LEVELS, Level
from sim.looks import LookRandomizer
from sim.randomization import preset
from sim.stager import make_texture
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["CASES", "bench_windows", "markdown_table"]

CASES: tuple[tuple[str, str, int | None], ...] = (
    ("full", "acq", None), ("window 32", "acq", 32), ("window 64", "acq", 64),
    ("window 64", "sensor", 64), ("window 128", "sensor", 128),
)
"""(name, camera: the acquisition frame ``acq`` or the ``sensor``, window side in pixels; None: the full frame)."""


class _Stage:
    """One world dressed with a level's looks; every draw is repeated bit for bit in a twin."""

    def __init__(self, level: Level, looks: str) -> None:
        self.level, self.world = level, World(level.world)
        self.looks = LookRandomizer(self.world, preset(looks), level.solid_distractors)
        self.names = {b: n for n, b in self.world.bodies.items()}
        self.images: dict[tuple[str, int], np.ndarray] = {}

    def scene(self, seed: int, base: CameraConfig) -> tuple[CameraConfig, LightConfig, np.ndarray]:
        """Scene ``seed``: the level's ball and bucket, its looks; the camera, light and ball."""
        rng = np.random.default_rng(seed)
        draw = self.level.scene.draw(rng, self.level.world)
        self.level.scene.stage(self.world, draw)
        camera, light = self.looks.draw(rng, base, draw.ball_xyz)
        return camera, dataclasses.replace(light, shadow=False), draw.ball_xyz

    def texture_of(self, body: int) -> tuple[object, np.ndarray] | None:
        """The texture the looks gave ``body`` last: its ``(kind, variant)`` and image."""
        key = self.looks.stager.applied.get(self.names.get(body, ""))
        if key is not None and key not in self.images:
            self.images[key] = make_texture(*key)
        return None if key is None else (key, self.images[key])

    def pose(self, ball_xyz: np.ndarray, tip_xyz: np.ndarray) -> None:
        """The ball at ``ball_xyz`` and the bat tip at ``tip_xyz`` (metres, world) where reachable."""
        self.world.reset_ball(ball_xyz)
        ik = inverse(tip_xyz, arm=self.level.world.arm)
        if bool(ik.reachable):
            self.world.reset_arm(ik.q_rad)


def _egl(level: Level, looks: str) -> tuple[_Stage | None, str]:
    """A twin stage whose client renders through the eglRenderer plugin, or None and why not."""
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return None, "pybullet's eglRenderer plugin is not installed"
    stage = _Stage(level, looks)
    with quiet_c_output():
        plugin = stage.world.client.loadPlugin(loader.get_filename(), "_eglRendererPlugin")  # type: ignore[attr-defined]
    if plugin < 0:
        stage.world.close()
        return None, "the eglRenderer plugin did not load (no EGL driver: install Mesa's libegl1 libegl-mesa0)"
    return stage, ""


def _egl_render(world: World, cam: CameraConfig, light: LightConfig, box: tuple[int, int, int, int] | None) -> Frame:
    """One render through the eglRenderer plugin, as :func:`sim.render` lays it out."""
    K, proj = (cam.K, cam.projection_matrix) if box is None else window_projection(cam, box)
    w, h = (cam.width, cam.height) if box is None else box[2:]
    _, _, rgba, depth, seg = world.client.getCameraImage(
        w, h, viewMatrix=cam.view_matrix.tolist(), projectionMatrix=np.asarray(proj, float).tolist(),
        lightDirection=list(light.direction), lightColor=list(light.color), lightDistance=light.distance,
        shadow=0, lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
        lightSpecularCoeff=light.specular, renderer=pb.ER_BULLET_HARDWARE_OPENGL)
    lut = world.class_lut()
    seg = np.asarray(seg, np.int64).reshape(h, w)
    return Frame(rgb=np.asarray(rgba, np.uint8).reshape(h, w, 4)[..., :3], mask=lut[np.clip(seg, -1, len(lut) - 2) + 1],
                 depth_m=cam.depth_from_buffer(np.asarray(depth).reshape(h, w)).astype(np.float32),
                 K=K, T_cam_world=cam.T_cam_world)


def _compare(frame: Frame, reference: Frame, box: tuple[int, int, int, int] | None) -> tuple[float, int, bool, float]:
    """Fraction of pixels with all three channels equal, max abs RGB difference, mask equal,
    max abs depth difference (metres)."""
    ref_rgb, ref_mask, ref_depth = reference.rgb, reference.mask, reference.depth_m
    if box is not None:
        u0, v0, w, h = box
        crop = np.s_[v0:v0 + h, u0:u0 + w]
        ref_rgb, ref_mask, ref_depth = ref_rgb[crop], ref_mask[crop], ref_depth[crop]
    diff = np.abs(frame.rgb.astype(np.int16) - ref_rgb)
    return (float(np.mean(np.all(diff == 0, axis=-1))), int(diff.max()), bool(np.array_equal(frame.mask, ref_mask)),
            float(np.abs(frame.depth_m - ref_depth).max()))


def bench_windows(level: str = "aim", renders: int = 300, scenes: int = 10, looks: str = "full",
                  acq_px: int = 128, sensor_px: int = 512, seed: int = 0, egl: bool = True,
                  progress: Callable[[int], object] | None = None) -> dict:
    """Time every method on every case, ``renders`` states in all over ``scenes`` scenes.

    Returns:
        ``{"rows": [...], "methods": [...], "skipped": {method: reason}, ...}``; a row per case
        and method: median and mean milliseconds (the mean carries the compositor's background,
        drawn once per scene), the ratio of TinyRenderer's median to the method's, and the
        pixels against TinyRenderer's full render (worst equal-pixel fraction, max abs RGB
        difference, how many masks were equal).
    """
    lvl = LEVELS[level]
    stage = _Stage(lvl, looks)
    twin, why = _egl(lvl, looks) if egl else (None, "--no-egl")
    compositor = WindowRenderer(stage.world)
    light_client = LightClientRenderer(stage.world, stage.texture_of)
    methods: dict[str, Callable] = {
        "tiny": lambda cam, lt, box: render(stage.world, cam, lt) if box is None else render_window(stage.world, cam, lt, box),
        "compositor": lambda cam, lt, box: compositor.render(cam, lt, box),
        "light": lambda cam, lt, box: light_client.render(cam, lt, box),
    }
    if twin is not None:
        methods["egl"] = lambda cam, lt, box: _egl_render(twin.world, cam, lt, box)
    names = list(methods)
    times = {(c, m): [] for c in range(len(CASES)) for m in names}
    pixels = {(c, m): [] for c in range(len(CASES)) for m in names}
    rng = np.random.default_rng(seed)
    per_scene = max(1, -(-renders // scenes))
    done = 0
    for s in range(scenes):
        base = dataclasses.replace(lvl.world.camera, width=acq_px, height=acq_px)
        cam, light, ball0 = stage.scene(seed + s, base)
        if twin is not None:
            twin.scene(seed + s, base)
        cams = {"acq": cam, "sensor": dataclasses.replace(cam, width=sensor_px, height=sensor_px)}
        for _ in range(min(per_scene, renders - done)):
            ball = ball0 + np.array([*rng.uniform(-0.04, 0.04, 2), rng.choice([0.0, rng.uniform(0.0, 0.08)])])
            tip = ball + np.array([-rng.uniform(0.03, 0.12), rng.uniform(-0.05, 0.05), 0.0])
            for st in (stage, twin) if twin is not None else (stage,):
                st.pose(ball, tip)
            refs = {k: render(stage.world, c, light) for k, c in cams.items()}
            for c, (_, which, side) in enumerate(CASES):
                camera = cams[which]
                box = None if side is None else clamp_window(camera.camera.project(ball), (side, side),
                                                             (camera.width, camera.height))
                for m in names[done % len(names):] + names[:done % len(names)]:
                    t0 = time.perf_counter()
                    frame = methods[m](camera, light, box)
                    times[(c, m)].append(time.perf_counter() - t0)
                    pixels[(c, m)].append(_compare(frame, refs[which], box))
            done += 1
            if progress is not None:
                progress(1)
    light_client.close()
    for st in (stage, twin):
        if st is not None:
            st.world.close()
    rows = []
    for c, (name, which, side) in enumerate(CASES):
        base_ms = float(np.median(times[(c, "tiny")])) * 1e3
        for m in names:
            t, p = np.asarray(times[(c, m)]) * 1e3, pixels[(c, m)]
            rows.append({"case": name, "camera_px": acq_px if which == "acq" else sensor_px, "window_px": side,
                         "method": m, "median_ms": float(np.median(t)), "mean_ms": float(np.mean(t)),
                         "speedup": base_ms / float(np.median(t)), "equal_px_min": min(q[0] for q in p),
                         "equal_px_mean": float(np.mean([q[0] for q in p])), "max_abs_diff": max(q[1] for q in p),
                         "masks_equal": sum(q[2] for q in p), "depth_max_abs_m": max(q[3] for q in p),
                         "renders": len(p)})
    return {"level": level, "looks": looks, "renders": done, "scenes": scenes, "seed": seed,
            "acq_px": acq_px, "sensor_px": sensor_px, "methods": names, "skipped": {} if twin else {"egl": why},
            "background_renders": compositor.background_renders, "rows": rows}


def markdown_table(result: dict) -> str:
    """The rows of :func:`bench_windows` as a Markdown table."""
    lines = ["| case | camera px | method | median ms | mean ms | TinyRenderer / method | equal px (min / mean) "
             "| max abs diff | masks equal | depth max diff m |",
             "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in result["rows"]:
        lines.append(f"| {r['case']} | {r['camera_px']} | {r['method']} | {r['median_ms']:.3f} | {r['mean_ms']:.3f} "
                     f"| {r['speedup']:.2f} | {r['equal_px_min']:.4f} / {r['equal_px_mean']:.4f} | {r['max_abs_diff']} "
                     f"| {r['masks_equal']}/{r['renders']} | {r['depth_max_abs_m']:.1e} |")
    return "\n".join(lines)
