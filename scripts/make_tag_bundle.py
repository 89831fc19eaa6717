"""Printable tag bundles for the aruco pose source (PNG with DPI metadata, print at 100 %).

Alvar's own marker codes (ar_track_alvar) are not in OpenCV's dictionaries, so the bundles
are printed as ArUco or AprilTag codes (default AprilTag 36h11, which OpenCV detects natively).
Two sheets are written, laid out as the defaults of `ArucoSettings`:

- reference bundle (ids 0-3, master 0): fixed near the plate; measure the master tag's centre
  and orientation from the plate's bottom-left corner and set lab.aruco.master_in_plate;
- robot bundle (ids 4-7, master 4): on top of the robot; measure its mounting and set
  lab.aruco.bundle_in_robot.

The reference sheet (about 39 × 44 cm) needs A2 or a plotter; alternatively print the single-tag
sheets and glue them at the layout's centres (or measure where they ended up and set
lab.aruco.reference.centers to the measured values).

After printing, measure a tag's black square: the tag side in the config must be the printed
one. A 10 cm scale bar on each sheet checks the printer's scaling.

    python scripts/make_tag_bundle.py --out tags/ --dpi 300
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from ugw_slam.io.adapters.aruco import ArucoSettings, TagBundle, bundle_image

INCH = 0.0254


def sheet(bundle: TagBundle, name: str, dictionary: str, dpi: float) -> tuple[np.ndarray, dict]:
    """The bundle image with a caption and a 10 cm scale bar below it."""
    ppm = dpi / INCH
    img, _ = bundle_image(bundle, dictionary, ppm, margin=0.02)
    footer = np.full((round(0.045 * ppm), img.shape[1]), 255, np.uint8)
    bar = round(0.10 * ppm)
    y0, x0 = round(0.005 * ppm), round(0.02 * ppm)
    footer[y0:y0 + max(2, round(0.002 * ppm)), x0:x0 + bar] = 0
    side_mm = 1e3 * round(bundle.size * ppm) / ppm
    ids = ", ".join(str(i) for i in bundle.ids)
    text = [f"{name}: {dictionary}, ids {ids}, master {bundle.master_id}",
            f"tag side {side_mm:.1f} mm; bar = 100 mm; print at 100 %"]
    scale = 0.0008 * ppm / 1.0
    for k, line in enumerate(text):
        cv2.putText(footer, line, (x0, round((0.02 + 0.011 * k) * ppm)),
                    cv2.FONT_HERSHEY_SIMPLEX, scale / 10, 0, max(1, round(scale / 8)), cv2.LINE_AA)
    info = {"name": name, "dictionary": dictionary, "ids": list(bundle.ids),
            "master_id": bundle.master_id, "tag_side_m": side_mm / 1e3,
            "centers_m": [list(c) for c in bundle.centers], "dpi": dpi}
    return np.vstack([img, footer]), info


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("tags"), help="output directory")
    p.add_argument("--dpi", type=float, default=300.0, help="printer resolution [dots/inch]")
    p.add_argument("--dictionary", default=ArucoSettings().dictionary,
                   help="OpenCV ArUco/AprilTag dictionary, e.g. DICT_APRILTAG_36h11, DICT_4X4_50")
    args = p.parse_args()
    settings = ArucoSettings(dictionary=args.dictionary)
    args.out.mkdir(parents=True, exist_ok=True)
    infos = []
    for name, bundle in (("reference", settings.reference), ("robot", settings.robot)):
        img, info = sheet(bundle, name, args.dictionary, args.dpi)
        path = args.out / f"{name}_bundle.png"
        Image.fromarray(img).save(path, dpi=(args.dpi, args.dpi))
        info["file"] = str(path)
        info["size_mm"] = [round(1e3 * s / (args.dpi / INCH), 1) for s in img.shape[::-1]]
        single = []
        for tag_id in bundle.ids:  # one sheet per tag, to place at the layout's centres
            one = TagBundle(ids=(tag_id,), size=bundle.size, centers=((0.0, 0.0),),
                            master_id=tag_id)
            tag_img, _ = sheet(one, f"{name} tag", args.dictionary, args.dpi)
            tag_path = args.out / f"{name}_tag_{tag_id}.png"
            Image.fromarray(tag_img).save(tag_path, dpi=(args.dpi, args.dpi))
            single.append(str(tag_path))
        info["single_tags"] = single
        infos.append(info)
    for info in infos:
        print(json.dumps(info))


if __name__ == "__main__":
    main()
