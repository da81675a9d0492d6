"""Imports a BVH in headless Blender and measures what an animator sees (docs/output-frame.md).

    blender -b --factory-startup --python-exit-code 1 -P tests/blender/check_bvh.py -- FILE.bvh \
        --bones 24 --fps 60 --frames N

Uses Blender's own BVH importer (bpy.ops.import_anim.bvh, Y-up files turned into Blender's Z-up)
and checks: the bone count, the scene's frame rate, the keyframes of the action, the lowest bone head over the
take between 0 and --max-floor-gap metres above z = 0 (Blender's floor), and the first frame's root
head within --origin-tolerance of the origin horizontally. Prints one JSON line of the measurements
and one line per failed check; exits 1 when a check fails.
"""
import argparse
import builtins
import json
import sys

import bpy

# Blender 3.4's importer opens the file with mode 'rU'; Python 3.11 removed the 'U' flag (it was a
# no-op since Python 3), so drop it instead of failing.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    if isinstance(mode, str) and "U" in mode:
        mode = mode.replace("U", "") or "r"
    return _open(file, mode, *args, **kwargs)


builtins.open = _open_without_u


def main(argv):
    parser = argparse.ArgumentParser(prog="check_bvh.py")
    parser.add_argument("bvh")
    parser.add_argument("--bones", type=int, required=True)
    parser.add_argument("--fps", type=float, required=True)
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--max-floor-gap", type=float, default=0.15)
    parser.add_argument("--origin-tolerance", type=float, default=0.01)
    args = parser.parse_args(argv)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(filepath=args.bvh, global_scale=1.0, frame_start=1, use_fps_scale=False,
                                     update_scene_fps=True, update_scene_duration=True, axis_forward="-Z",
                                     axis_up="Y")
    if result != {"FINISHED"}:
        print(f"{args.bvh}: Blender's BVH importer returned {result}")
        return 1
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(armatures) != 1:
        print(f"{args.bvh}: expected one armature, got {len(armatures)}")
        return 1
    armature = armatures[0]
    scene = bpy.context.scene
    bones = len(armature.data.bones)
    fps = scene.render.fps / scene.render.fps_base
    # The frames are the keyframes the importer made (the scene's end it sets one past the last).
    action = armature.animation_data.action if armature.animation_data else None
    if action is None or not action.fcurves:
        print(f"{args.bvh}: the import has no animation")
        return 1
    frames = max(len(curve.keyframe_points) for curve in action.fcurves)
    first_frame, last_frame = (int(round(f)) for f in action.frame_range)
    roots = [b for b in armature.pose.bones if b.parent is None]

    lowest = float("inf")
    lowest_frame = None
    first_root = None
    for frame in range(first_frame, last_frame + 1):
        scene.frame_set(frame)
        for bone in armature.pose.bones:
            z = (armature.matrix_world @ bone.head).z
            if z < lowest:
                lowest, lowest_frame = z, frame
        if frame == first_frame and len(roots) == 1:
            first_root = armature.matrix_world @ roots[0].head

    measured = {"file": args.bvh, "bones": bones, "fps": fps, "frames": frames, "lowest_bone_head_z_m": lowest,
                "lowest_frame": lowest_frame,
                "first_root_m": list(first_root) if first_root is not None else None}
    print("measured: " + json.dumps(measured))

    failures = []
    if bones != args.bones:
        failures.append(f"bones: expected {args.bones}, got {bones}")
    if abs(fps - args.fps) > 1e-6:
        failures.append(f"fps: expected {args.fps}, got {fps}")
    if frames != args.frames:
        failures.append(f"frames: expected {args.frames}, got {frames}")
    if not 0.0 <= lowest <= args.max_floor_gap:
        failures.append(f"lowest bone head over the take: expected between 0 and {args.max_floor_gap} m above z = 0, "
                        f"got z = {lowest:.4f} m at frame {lowest_frame}")
    if first_root is None:
        failures.append(f"root: expected one root bone, got {len(roots)}")
    elif (first_root.x ** 2 + first_root.y ** 2) ** 0.5 > args.origin_tolerance:
        failures.append(f"first root: expected within {args.origin_tolerance} m of the origin horizontally, got "
                        f"x = {first_root.x:.4f}, y = {first_root.y:.4f} m")
    for f in failures:
        print(f"{args.bvh}: {f}")
    print("blender check " + ("failed" if failures else "ok"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []))
