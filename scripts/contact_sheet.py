"""A contact sheet of a physics bake: the mocap (every frame) above the bake of its sparse keys.

    .venv-test/bin/python scripts/contact_sheet.py CLIP.bvh --out docs/contact_sheet.png \\
        [--controller planner|policy|tracker] [--budget N] [--policy FILE|none] \\
        [--interval 1.0] [--assist 0] [--every 0.5] [--seconds 0 (whole clip)] \\
        [--samples 8] [--size 240x320]

Runs with the bpy module (or ``blender -b --python scripts/contact_sheet.py -- ARGS``). From an
empty factory scene it imports the BVH with Blender's own importer, copies its action as the
ground truth, thins the imported action to keys every ``--interval`` seconds and bakes them with
the add-on's own bake (``blender_addon.blender.bake.bake``, what the operator and the batch
script run), giving ``<action>_physics``. The armature gets one capsule per bone (blue for the
mocap, orange for the physics result), a checker floor, a sun and a camera that follows the
root in a 3/4 side view; Cycles on the CPU renders a frame every ``--every`` seconds of the
first ``--seconds`` for both rows, and the tiles are put together in NumPy, labelled with
Blender's own font (``blf.draw_buffer`` into an ``imbuf``) and written as one PNG. Key frames'
tiles have a gold border. No extra packages (no matplotlib, no PIL).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

MOCAP_RGB = (0.20, 0.42, 0.85)
PHYSICS_RGB = (0.90, 0.45, 0.12)
KEY_BORDER_RGB = (0.95, 0.75, 0.05)
PAPER_RGB = (1.0, 1.0, 1.0)
INK_RGB = (0.1, 0.1, 0.1)


# ---------------------------------------------------------------- bpy-free pieces

def parse_size(text: str) -> tuple[int, int]:
    """"240x320" -> (width, height)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r}: expected WIDTHxHEIGHT") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"size {text!r}: at least 16x16")
    return w, h


def sample_times(seconds: float, every: float) -> np.ndarray:
    """0, every, 2 every, ... up to ``seconds`` (inclusive)."""
    n = int(math.floor(seconds / every + 1e-6))
    return np.round(np.arange(n + 1) * every, 6)


def is_key_time(t: float, interval: float) -> bool:
    q = t / interval
    return abs(q - round(q)) < 1e-6


def key_frames_wanted(first: float, last: float, step: float, seconds_frames: float
                      ) -> np.ndarray:
    """Key frames first, first + step, ... covering ``seconds_frames`` after ``first`` (one key
    at or after its end, if the clip has it)."""
    n = int(math.ceil(seconds_frames / step - 1e-6))
    frames = first + step * np.arange(n + 1)
    return frames[frames <= last + 1e-3]


# radius (in hip heights) of the segment from a joint's parent to the joint, by the joint's
# canonical name (sides dropped); leaf joints (end sites) get a piece beyond them: (length, radius)
SEGMENT_RADIUS = {"Spine": 0.12, "Chest": 0.12, "Neck": 0.10, "Head": 0.05, "Shoulder": 0.06,
                  "UpperArm": 0.055, "LowerArm": 0.05, "Hand": 0.042, "UpperLeg": 0.08,
                  "LowerLeg": 0.075, "Foot": 0.058, "Toes": 0.045}
LEAF_PIECE = {"Head": (0.22, 0.1), "Hand": (0.09, 0.045), "Toes": (0.07, 0.04)}


def capsule(length: float, radius: float, around: int = 12, cap_rings: int = 3
            ) -> tuple[list[tuple[float, float, float]], list[tuple[int, ...]]]:
    """A capsule along +Y from y = 0 to ``length``, radius ``radius`` (at most half the
    length): vertices and quad/triangle faces."""
    r = min(radius, 0.5 * length)
    rings = []  # (y, ring radius)
    for i in range(cap_rings, 0, -1):  # bottom cap, pole excluded
        a = 0.5 * math.pi * i / cap_rings
        rings.append((r - r * math.sin(a), r * math.cos(a)))
    rings.append((r, r))
    rings.append((length - r, r))
    for i in range(1, cap_rings + 1):
        a = 0.5 * math.pi * i / cap_rings
        rings.append((length - r + r * math.sin(a), r * math.cos(a)))
    verts = [(0.0, 0.0, 0.0)]
    for y, rr in rings:
        for k in range(around):
            a = 2 * math.pi * k / around
            verts.append((rr * math.cos(a), y, rr * math.sin(a)))
    verts.append((0.0, length, 0.0))
    faces: list[tuple[int, ...]] = []
    top = len(verts) - 1
    for k in range(around):
        faces.append((0, 1 + (k + 1) % around, 1 + k))
    for j in range(len(rings) - 1):
        a0, a1 = 1 + j * around, 1 + (j + 1) * around
        for k in range(around):
            k1 = (k + 1) % around
            faces.append((a0 + k, a0 + k1, a1 + k1, a1 + k))
    last = 1 + (len(rings) - 1) * around
    for k in range(around):
        faces.append((last + k, last + (k + 1) % around, top))
    return verts, faces


def _role(canonical: str | None) -> str | None:
    return canonical[:-2] if canonical and canonical[-2:] in ("_L", "_R") else canonical


def body_segments(parents: list[int], heads: np.ndarray, roles: list[str | None],
                  drawn: list[int], scale: float
                  ) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """Capsules ``(bone, start, end, radius)`` (rest armature space) for the bones ``drawn``:
    one from each bone's head to each drawn child's head (the rig's bones need not be
    connected: a BVH importer's bones are joint offsets, their tails are guesses), and a piece
    beyond each leaf (head, hands, toes) along its parent's direction."""
    drawn_set = set(drawn)
    out = []
    for j in drawn:
        children = [c for c in drawn if parents[c] == j]
        for c in children:
            a, b = heads[j], heads[c]
            length = float(np.linalg.norm(b - a))
            if length < 1e-3 * scale:
                continue
            rad = SEGMENT_RADIUS.get(_role(roles[c]) or "")
            rad = rad * scale if rad else float(np.clip(0.2 * length, 0.035 * scale,
                                                        0.07 * scale))
            out.append((j, a, b, rad))
        if not children and parents[j] in drawn_set:
            d = heads[j] - heads[parents[j]]
            if np.linalg.norm(d) < 1e-6 * scale:
                continue
            d = d / np.linalg.norm(d)
            length, rad = LEAF_PIECE.get(_role(roles[j]) or "", (0.08, 0.04))
            out.append((j, heads[j], heads[j] + d * length * scale, rad * scale))
    return out


def camera_offset(travel_xy: np.ndarray, distance: float, azimuth_deg: float = 30.0,
                  elevation_deg: float = 16.0) -> np.ndarray:
    """Camera position relative to its target: ``azimuth_deg`` from the side of the travel
    direction towards its front (0: side-on, 90: from the front), a little above."""
    f = np.asarray(travel_xy, dtype=np.float64)
    f = f / np.linalg.norm(f) if np.linalg.norm(f) > 1e-9 else np.array([1.0, 0.0])
    side = np.array([f[1], -f[0]])  # the character's right-hand side
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    horiz = math.cos(a) * side + math.sin(a) * f
    return distance * np.array([math.cos(e) * horiz[0], math.cos(e) * horiz[1], math.sin(e)])


def follow_height(hips_height: float, scale: float) -> float:
    """Height above the floor the camera aims at: the middle of a standing body (0.95 hip
    heights), lower for a fallen one."""
    return 0.45 * scale + 0.5 * float(np.clip(hips_height, 0.0, 1.2 * scale))


@dataclass(frozen=True)
class Layout:
    """Margins (pixels) of a sheet of ``tile_w`` x ``tile_h`` tiles; ``k`` scales them and the
    label sizes with the tile height (1 at 160 px, at most 2)."""

    tile_w: int
    tile_h: int

    @property
    def k(self) -> float:
        return float(np.clip(self.tile_h / 160.0, 1.0, 2.0))

    def px(self, base: float) -> int:
        return int(round(base * self.k))

    @property
    def title(self) -> int:
        return self.px(30)

    @property
    def header(self) -> int:
        return self.px(22)

    @property
    def left(self) -> int:
        return self.px(118)

    @property
    def foot(self) -> int:
        return self.px(20)

    gap: int = 4
    border: int = 5

    def size(self, rows: int, cols: int) -> tuple[int, int]:
        """(width, height) of the sheet."""
        return (self.left + cols * (self.tile_w + self.gap),
                self.title + self.header + rows * (self.tile_h + self.gap) - self.gap
                + self.foot)

    def origin(self, row: int, col: int) -> tuple[int, int]:
        """(x, y) of a tile's top-left corner, y down from the top."""
        return (self.left + col * (self.tile_w + self.gap),
                self.title + self.header + row * (self.tile_h + self.gap))


def tile_sheet(tiles: list[list[np.ndarray]], keyed: list[bool]) -> np.ndarray:
    """Tiles [row][col] (H x W x 3+ floats, top row first) on white paper, the columns in
    ``keyed`` with a border; an H x W x 3 array, top row first."""
    th, tw = tiles[0][0].shape[:2]
    lay = Layout(tw, th)
    w, h = lay.size(len(tiles), len(tiles[0]))
    sheet = np.empty((h, w, 3), dtype=np.float32)
    sheet[:] = PAPER_RGB
    for r, row in enumerate(tiles):
        for c, tile in enumerate(row):
            x, y = lay.origin(r, c)
            sheet[y:y + th, x:x + tw] = tile[..., :3]
            if keyed[c]:
                b = lay.border
                for sl in ((slice(y, y + b), slice(x, x + tw)),
                           (slice(y + th - b, y + th), slice(x, x + tw)),
                           (slice(y, y + th), slice(x, x + b)),
                           (slice(y, y + th), slice(x + tw - b, x + tw))):
                    sheet[sl] = KEY_BORDER_RGB
    return sheet


def sheet_labels(lay: Layout, times: np.ndarray, title: str, row_names, footer: str
                 ) -> list[tuple[float, float, str, float, bool]]:
    """``(x, y from the top, text, size px, centred)`` of every label."""
    k = lay.k
    labels = [(8 * k, 7 * k, title, 14 * k, False)]
    for c, t in enumerate(times):
        x, _ = lay.origin(0, c)
        labels.append((x + lay.tile_w / 2, lay.title + 3 * k, f"{t:g} s", 13 * k, True))
    for r, (name, sub) in enumerate(row_names):
        _, y = lay.origin(r, 0)
        labels.append((6 * k, y + lay.tile_h / 2 - 18 * k, name, 15 * k, False))
        labels.append((6 * k, y + lay.tile_h / 2 + 2 * k, sub, 11 * k, False))
    h = lay.size(len(row_names), len(times))[1]
    labels.append((6 * k, h - lay.foot + 4 * k, footer, 11 * k, False))
    return labels


# ---------------------------------------------------------------- scene

def empty_scene(fps_hint: int = 30):
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = fps_hint
    return scene


def import_clip(path: Path):
    import bpy

    bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True,
                            update_scene_duration=True)
    obj = bpy.context.active_object
    if obj is None or obj.type != "ARMATURE":
        raise SystemExit(f"error: {path}: the BVH importer made no armature")
    return obj


def thin_to_keys(obj, keep_frames: np.ndarray) -> None:
    """Keep only the keys of the assigned action at ``keep_frames``."""
    from blender_addon.blender import action_io

    fcs = action_io.curves(obj.animation_data.action, action_io.assigned_slot(obj))
    for fc in fcs:
        n = len(fc.keyframe_points)
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        co = co.reshape(-1, 2)
        keep = co[np.any(np.abs(co[:, :1] - keep_frames[None, :]) < 1e-3, axis=1)]
        fc.keyframe_points.clear()
        fc.keyframe_points.add(len(keep))
        fc.keyframe_points.foreach_set("co", keep.ravel())
        fc.update()


def body_bones(obj) -> tuple[str, dict[str, str], list[str]]:
    """(the hips bone, {bone: canonical joint}, the bones to give a body: the hips and
    everything below it)."""
    from blender_addon.blender.bake_logic import resolve_bones
    from blender_addon.blender.rig_read import armature_rest

    _, bones = resolve_bones(armature_rest(obj), {}, "auto")
    hips = obj.data.bones[bones["Hips"]]
    roles = {bone: joint for joint, bone in bones.items()}
    return hips.name, roles, [hips.name] + [b.name for b in hips.children_recursive]


def material(name: str, rgb, roughness: float = 0.5):
    import bpy

    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # before 5.0 (where use_nodes is deprecated)
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def add_body(obj, roles: dict[str, str], drawn: list[str], scale: float, mat) -> None:
    """One mesh object of capsules per drawn bone, parented to it."""
    import bpy
    from mathutils import Matrix, Vector

    bones = obj.data.bones
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    heads = np.array([tuple(b.head_local) for b in bones])
    segments = body_segments(parents, heads, [roles.get(n) for n in names],
                             [index[n] for n in drawn], scale)
    per_bone: dict[int, list] = {}
    for j, a, b, rad in segments:
        per_bone.setdefault(j, []).append((a, b, rad))
    for j, pieces in per_bone.items():
        bone = bones[j]
        # a bone-parented object sits at the bone's tail: armature space -> that frame
        to_local = (bone.matrix_local @ Matrix.Translation((0, bone.length, 0))).inverted()
        verts, faces = [], []
        for a, b, rad in pieces:
            v, f = capsule(float(np.linalg.norm(b - a)), rad)
            place = Vector((b - a).tolist()).to_track_quat("Y", "Z").to_matrix().to_4x4()
            place.translation = Vector(a.tolist())
            m = to_local @ place
            base = len(verts)
            verts += [tuple(m @ Vector(p)) for p in v]
            faces += [tuple(base + i for i in face) for face in f]
        mesh = bpy.data.meshes.new(f"body_{bone.name}")
        mesh.from_pydata(verts, [], faces)
        mesh.shade_smooth()
        mesh.materials.append(mat)
        part = bpy.data.objects.new(f"body_{bone.name}", mesh)
        bpy.context.scene.collection.objects.link(part)
        part.parent = obj
        part.parent_type = "BONE"
        part.parent_bone = bone.name
        part.matrix_parent_inverse.identity()
        part.matrix_basis.identity()


def add_floor(z: float, scale: float):
    """A big plane with a checker of squares ~half the hip height."""
    import bpy

    mesh = bpy.data.meshes.new("floor")
    s = 200.0 * scale
    mesh.from_pydata([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)], [], [(0, 1, 2, 3)])
    floor = bpy.data.objects.new("floor", mesh)
    floor.location.z = z
    bpy.context.scene.collection.objects.link(floor)
    mat = material("floor", (0.8, 0.8, 0.8), roughness=0.9)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    coord = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (1.0 / scale,) * 3
    checker = nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 1.0
    checker.inputs["Color1"].default_value = (0.75, 0.75, 0.72, 1.0)
    checker.inputs["Color2"].default_value = (0.45, 0.45, 0.43, 1.0)
    links.new(coord.outputs["Object"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], checker.inputs["Vector"])
    links.new(checker.outputs["Color"], nodes["Principled BSDF"].inputs["Base Color"])
    mesh.materials.append(mat)
    return floor


def add_lights_and_camera(scale: float):
    import bpy
    from mathutils import Euler

    scene = bpy.context.scene
    sun = bpy.data.lights.new("sun", "SUN")
    sun.energy = 3.5
    sun.angle = math.radians(3.0)
    sun_obj = bpy.data.objects.new("sun", sun)
    sun_obj.rotation_euler = Euler((math.radians(40), math.radians(10), math.radians(30)))
    scene.collection.objects.link(sun_obj)
    world = bpy.data.worlds.new("world")
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.55, 0.62, 0.72, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.7
    scene.world = world
    cam = bpy.data.cameras.new("camera")
    cam.sensor_fit = "VERTICAL"
    cam.sensor_height = 24.0
    cam.lens = 35.0
    cam.clip_start = 0.05 * scale
    cam.clip_end = 300.0 * scale
    cam_obj = bpy.data.objects.new("camera", cam)
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj
    return cam_obj


def aim_camera(cam_obj, target: np.ndarray, offset: np.ndarray) -> None:
    from mathutils import Vector

    cam_obj.location = Vector((target + offset).tolist())
    cam_obj.rotation_euler = Vector((-offset).tolist()).to_track_quat("-Z", "Y").to_euler()


def cycles_settings(scene, size: tuple[int, int], samples: int) -> None:
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = True
    scene.cycles.max_bounces = 2
    scene.cycles.diffuse_bounces = 1
    scene.cycles.glossy_bounces = 1
    scene.cycles.transmission_bounces = 0
    scene.cycles.volume_bounces = 0
    scene.cycles.transparent_max_bounces = 0
    scene.cycles.caustics_reflective = scene.cycles.caustics_refractive = False
    scene.render.use_persistent_data = True
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.view_settings.view_transform = "Standard"


def hips_world(obj, hips: str) -> np.ndarray:
    return np.array(obj.matrix_world @ obj.pose.bones[hips].head)


def lowest_point(obj, bones: list[str]) -> float:
    mw = obj.matrix_world
    return min(min((mw @ obj.pose.bones[b].head).z, (mw @ obj.pose.bones[b].tail).z)
               for b in bones)


def read_png(path: Path) -> np.ndarray:
    """An H x W x 4 float array, top row first."""
    import bpy

    img = bpy.data.images.load(str(path))
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]


def write_png(arr: np.ndarray, path: Path) -> None:
    """Write an H x W x 3 float array (top row first, display values) as a PNG."""
    import bpy

    h, w = arr.shape[:2]
    img = bpy.data.images.new("sheet", w, h, alpha=False)
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = np.clip(arr, 0.0, 1.0)
    img.pixels.foreach_set(rgba[::-1].ravel())
    img.filepath_raw = str(path)
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def draw_labels(path: Path, labels: list[tuple[float, float, str, float, bool]]) -> None:
    """Draw ``sheet_labels`` into the PNG at ``path`` with Blender's own UI font
    (``draw_buffer`` needs no GPU; ``draw`` would)."""
    import blf
    import imbuf

    ib = imbuf.load(str(path))
    w, h = ib.size
    font = 0
    with blf.bind_imbuf(font, ib):
        blf.color(font, *INK_RGB, 1.0)
        for x, y, text, size, centred in labels:
            blf.size(font, size)
            while not centred and size > 7 and blf.dimensions(font, text)[0] > w - x - 4:
                size *= 0.92  # shrink a long line to fit the sheet
                blf.size(font, size)
            if centred:
                x -= blf.dimensions(font, text)[0] / 2
            blf.position(font, x, h - y - size, 0)
            blf.draw_buffer(font, text)
    imbuf.write(ib, filepath=str(path))


# ---------------------------------------------------------------- main

def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="contact_sheet.py", description=__doc__.split("\n")[0])
    p.add_argument("clip", type=Path, help="the BVH clip")
    p.add_argument("--out", type=Path, required=True, help="the PNG to write")
    p.add_argument("--controller", choices=("planner", "policy", "tracker"), default="planner",
                   help="what drives the body (planner, the physics default)")
    p.add_argument("--budget", type=int, default=None, help="planner: samples per 0.1 s")
    p.add_argument("--policy", default=None, help="ONNX policy for --controller policy; "
                   "default: the bundled one")
    p.add_argument("--interval", type=float, default=1.0, help="seconds between keys (1)")
    p.add_argument("--save-blend", type=Path, default=None, metavar="FILE",
                   help="also save the scene (the bake assigned, the keyed and mocap actions "
                        "kept) as this .blend")
    p.add_argument("--assist", type=float, default=0.0, help="pelvis assist 0..1 (0: fully "
                   "physical)")
    p.add_argument("--every", type=float, default=0.5, help="seconds between tiles (0.5)")
    p.add_argument("--seconds", type=float, default=0.0,
                   help="seconds shown (0, the default: the whole clip)")
    p.add_argument("--samples", type=int, default=8, help="Cycles samples per tile (8)")
    p.add_argument("--size", type=parse_size, default=(240, 320), metavar="WxH",
                   help="tile size in pixels (240x320)")
    return p


def run(args: argparse.Namespace) -> int:
    import bpy

    import blender_addon
    from blender_addon.blender import action_io
    from blender_addon.blender.bake import bake, user_errors
    from blender_addon.blender.bake_options import POLICY_AUTO, POLICY_TRACKER, BakeOptions

    t_start = time.perf_counter()
    if not args.clip.is_file():
        print(f"error: {args.clip}: no such file", file=sys.stderr)
        return 2
    scene = empty_scene()
    obj = import_clip(args.clip.resolve())
    fps = scene.render.fps / scene.render.fps_base
    source = obj.animation_data.action
    ident = getattr(action_io.assigned_slot(obj), "identifier", None)
    mocap = action_io.copy_action(source, f"{source.name}_mocap")
    f0 = float(scene.frame_start)
    last = float(scene.frame_end)
    step = round(args.interval * fps)
    seconds = args.seconds or (last - f0) / fps
    keys = key_frames_wanted(f0, last, step, seconds * fps)
    if len(keys) < 2:
        print(f"error: {args.clip}: too short for two keys {args.interval:g} s apart",
              file=sys.stderr)
        return 2
    thin_to_keys(obj, keys)

    policy = POLICY_AUTO if args.policy is None else (
        POLICY_TRACKER if args.policy == "none" else str(Path(args.policy).resolve()))
    options = BakeOptions(controller=args.controller, policy=policy, assist=args.assist,
                          budget=args.budget)
    blender_addon.register()
    try:
        res = bake(scene, obj, options)
    except user_errors() as exc:  # a bad policy file, an unmappable rig, a blow-up
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    finally:  # bpy 4.2's module crashes at exit with classes left registered
        blender_addon.unregister()
    physics = bpy.data.actions[res.action]
    t_bake = time.perf_counter() - t_start
    print(f"baked {res.frames} frames into {res.action} ({res.summary['policy']}) in "
          f"{t_bake:.1f} s", flush=True)

    hips, roles, bones = body_bones(obj)
    times = sample_times(min(seconds, (keys[-1] - f0) / fps), args.every)
    frames = f0 + times * fps
    # the rig's size, the floor and the view from the mocap
    action_io.assign(obj, mocap, ident)
    scene.frame_set(int(f0))
    scale = float(hips_world(obj, hips)[2] - lowest_point(obj, bones))  # ~ hip height
    lows, roots = [], []
    for f in frames:
        scene.frame_set(int(round(f)))
        lows.append(lowest_point(obj, bones))
        roots.append(hips_world(obj, hips))
    roots = np.array(roots)
    floor_z = min(lows) - 0.04 * scale  # the toe capsules' radius
    add_floor(floor_z, scale)
    mat = material("body", MOCAP_RGB, roughness=0.45)
    add_body(obj, roles, bones, scale, mat)
    cam = add_lights_and_camera(scale)
    offset = camera_offset(roots[-1, :2] - roots[0, :2], distance=3.9 * scale)
    cycles_settings(scene, args.size, args.samples)

    rows = [("mocap", mocap, MOCAP_RGB), ("physics", physics, PHYSICS_RGB)]
    tiles: list[list[np.ndarray]] = []
    t_render = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="contact_sheet_") as tmp:
        for r, (_, action, rgb) in enumerate(rows):
            action_io.assign(obj, action, ident)
            mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*rgb, 1)
            row = []
            for c, f in enumerate(frames):
                scene.frame_set(int(round(f)))
                root = hips_world(obj, hips)
                aim = floor_z + follow_height(root[2] - floor_z, scale)
                target = np.array([root[0], root[1], aim])
                aim_camera(cam, target, offset)
                path = Path(tmp) / f"tile_{r}_{c}.png"
                scene.render.filepath = str(path)
                bpy.ops.render.render(write_still=True)
                row.append(read_png(path))
            tiles.append(row)
            print(f"rendered the {rows[r][0]} row ({len(frames)} tiles)", flush=True)
    t_render = time.perf_counter() - t_render

    keyed = [is_key_time(t, args.interval) for t in times]
    sheet = tile_sheet(tiles, keyed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(sheet, args.out)
    lay = Layout(*args.size)
    w_sheet, h_sheet = lay.size(2, len(times))
    title = (f"{args.clip.name}: keys every {args.interval:g} s, {res.summary['policy']}, "
             + (f"assist {args.assist:g}; " if args.controller != "planner" else
                "fully physical; ")
             + f"falls: {', '.join(f'{f:g}' for f in res.summary['fall_frames']) or 'none'}; "
             "gold border: a key frame")
    names = (("mocap", "(every frame)"), ("physics", f"(keys every {args.interval:g} s)"))
    footer = (f"{len(times) * 2} Cycles CPU tiles, {args.samples} samples, "
              f"{args.size[0]}x{args.size[1]}; render {t_render:.0f} s, "
              f"total {time.perf_counter() - t_start:.0f} s")
    labels = sheet_labels(lay, times, title, names, footer)
    draw_labels(args.out, labels)
    print(f"{args.out}: {len(times)} x 2 tiles ({w_sheet}x{h_sheet} px); bake {t_bake:.1f} s, "
          f"render {t_render:.1f} s, total {time.perf_counter() - t_start:.1f} s")
    if args.save_blend is not None:  # the baked result on the armature, as an animator opens it
        action_io.assign(obj, physics, ident)
        args.save_blend.parent.mkdir(parents=True, exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=str(args.save_blend.resolve()))
        print(f"saved {args.save_blend}")
    return 0


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    args = parser().parse_args(argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
