#!/usr/bin/env python3
"""Copies chosen key frames of a nuScenes scene into a small devkit-layout folder.

    make_nuscenes_fixture.py DATAROOT VERSION SCENE OUT INDEX...

Keeps the eight tables the converter reads, restricted to the chosen samples (their six
camera key frames with calibration and ego poses; sensor, log and map whole), the camera
JPEGs as they are, and the map rasters the map table names. The data stays nuScenes'
(CC BY-NC-SA 4.0): the folder gets that attribution.
"""
import json
import os
import shutil
import sys


def main():
    dataroot, version, scene_name, out = sys.argv[1:5]
    indices = [int(i) for i in sys.argv[5:]]
    src = os.path.join(dataroot, version)
    load = lambda name: json.load(open(os.path.join(src, name + ".json")))
    scenes = [s for s in load("scene") if s["name"] == scene_name]
    if not scenes:
        sys.exit(f"no scene {scene_name}")
    scene = scenes[0]
    samples = {s["token"]: s for s in load("sample")}
    chain, tok = [], scene["first_sample_token"]
    while tok:
        chain.append(samples[tok])
        tok = samples[tok]["next"]
    keep = [chain[i] for i in indices]
    keep_tokens = {s["token"] for s in keep}
    sensors = load("sensor")
    cams = {s["token"] for s in sensors if s["modality"] == "camera"}
    calib = {c["token"]: c for c in load("calibrated_sensor")}
    sd = [d for d in load("sample_data")
          if d["sample_token"] in keep_tokens and d["is_key_frame"]
          and calib[d["calibrated_sensor_token"]]["sensor_token"] in cams]
    ego_tokens = {d["ego_pose_token"] for d in sd}
    calib_tokens = {d["calibrated_sensor_token"] for d in sd}
    os.makedirs(os.path.join(out, version), exist_ok=True)

    def dump(name, rows):
        with open(os.path.join(out, version, name + ".json"), "w") as f:
            json.dump(rows, f, indent=0)

    # The chosen samples keep their order; prev/next point only at kept samples.
    for i, s in enumerate(keep):
        s = dict(s)
        s["prev"] = keep[i - 1]["token"] if i > 0 else ""
        s["next"] = keep[i + 1]["token"] if i + 1 < len(keep) else ""
        keep[i] = s
    scene = dict(scene, first_sample_token=keep[0]["token"],
                 last_sample_token=keep[-1]["token"], nbr_samples=len(keep))
    dump("scene", [scene])
    dump("sample", keep)
    dump("sample_data", sd)
    dump("calibrated_sensor", [calib[t] for t in sorted(calib_tokens)])
    dump("ego_pose", [e for e in load("ego_pose") if e["token"] in ego_tokens])
    dump("sensor", sensors)
    dump("log", load("log"))
    maps = load("map")
    dump("map", maps)
    for d in sd:
        dst = os.path.join(out, d["filename"])
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        shutil.copyfile(os.path.join(dataroot, d["filename"]), dst)
    for m in maps:
        dst = os.path.join(out, m["filename"])
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        shutil.copyfile(os.path.join(dataroot, m["filename"]), dst)


if __name__ == "__main__":
    main()
