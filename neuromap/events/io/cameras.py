"""Sensor sizes of known event cameras, and the names by which files identify them.

Used when a file does not state its geometry in so many words (``% geometry``, ``width``/``height``
attributes): a Prophesee RAW/DAT header names the HAL plugin that recorded it (``% plugin_name
hal_plugin_gen3_fx3``) or the sensor generation (``% generation 4.1``); an AEDAT4 stream names its
source camera (``DVXplorer_DXA00093``). When nothing names the camera, :func:`smallest_holding`
picks the smallest known sensor that holds every event (and the reader says so in a warning).

Each entry gives where its size comes from.
"""
from __future__ import annotations

import re
from typing import Optional

#: name -> (width, height, source)
SENSORS: dict[str, tuple[int, int, str]] = {
    "DAVIS240": (240, 180, "Brandli et al., IEEE JSSC 49(10), 2014: 240x180 APS/DVS pixels"),
    "ATIS": (304, 240, "Posch et al., IEEE JSSC 46(1), 2011: QVGA ATIS, 304x240 pixels"),
    "DVXplorer Lite": (320, 240, "iniVation DVXplorer Lite datasheet: 320x240"),
    "GenX320": (320, 320, "Prophesee GenX320 sensor documentation: 320x320"),
    "DAVIS346": (346, 260, "iniVation DAVIS346 datasheet: 346x260"),
    "Gen3 VGA": (640, 480, "Prophesee Gen3 (PPS3MVCD) sensor documentation: VGA 640x480"),
    "Gen3.1 VGA": (640, 480, "Prophesee Gen3.1 sensor documentation: VGA 640x480"),
    "DVXplorer": (640, 480, "iniVation DVXplorer datasheet: 640x480"),
    "Samsung DVS-Gen3": (640, 480, "Son et al., ISSCC 2017: 640x480 DVS"),
    "Gen4.1 HD": (1280, 720, "Finateu et al., ISSCC 2020 (Sony/Prophesee): 1280x720 stacked EVS"),
    "IMX636": (1280, 720, "Sony IMX636 / Prophesee EVK4 documentation: 1280x720"),
    "CeleX-5": (1280, 800, "Chen et al. (CelePixel), CeleX-5 1280x800; the paper's sensor"),
}

#: Prophesee HAL plugin names (OpenEB's hal_psee_plugins / Metavision SDK naming) -> sensor.
PLUGINS: dict[str, str] = {
    "hal_plugin_gen3_fx3": "Gen3 VGA",
    "hal_plugin_gen31_fx3": "Gen3.1 VGA",
    "hal_plugin_gen31_evk2": "Gen3.1 VGA",
    "hal_plugin_gen31_evk3": "Gen3.1 VGA",
    "hal_plugin_gen4_evk2": "Gen4.1 HD",
    "hal_plugin_gen41_evk2": "Gen4.1 HD",
    "hal_plugin_gen41_evk3": "Gen4.1 HD",
    "hal_plugin_imx636_evk3": "IMX636",
    "hal_plugin_imx636_evk4": "IMX636",
    "hal_plugin_genx320_evk3": "GenX320",
}

#: Prophesee sensor generations (``% generation`` / ``% sensor_generation`` header lines).
GENERATIONS: dict[str, str] = {"3.0": "Gen3 VGA", "3.1": "Gen3.1 VGA", "4.0": "Gen4.1 HD", "4.1": "Gen4.1 HD",
                               "4.2": "IMX636"}

#: iniVation camera name prefixes (AEDAT4 stream ``source``) -> sensor, longest first.
INIVATION: tuple[tuple[str, str], ...] = (
    ("dvxplorer_lite", "DVXplorer Lite"), ("dvxplorer", "DVXplorer"), ("dvxp", "DVXplorer"),
    ("davis346", "DAVIS346"), ("davis240", "DAVIS240"),
)


def size(name: str) -> tuple[int, int]:
    w, h, _ = SENSORS[name]
    return w, h


def from_prophesee_header(lines) -> Optional[tuple[str, tuple[int, int]]]:
    """``(camera, (W, H))`` named by a Prophesee header's plugin or generation line, or None."""
    for key in ("plugin_name", "generation", "sensor_generation"):
        for line in lines:
            m = re.match(rf"{key}\s+(\S+)\s*$", line.strip().lower())
            if not m:
                continue
            cam = PLUGINS.get(m.group(1)) if key == "plugin_name" else GENERATIONS.get(m.group(1))
            if cam:
                return cam, size(cam)
    return None


def from_inivation_name(text: str) -> Optional[tuple[str, tuple[int, int]]]:
    low = re.sub(r"[\s-]", "_", str(text).lower())
    for prefix, cam in INIVATION:
        if low.startswith(prefix) or f"_{prefix}" in low:
            return cam, size(cam)
    return None


def smallest_holding(width: int, height: int) -> tuple[Optional[str], tuple[int, int]]:
    """The known sensor of fewest pixels with at least ``width`` x ``height`` pixels, or
    ``(None, (width, height))`` when none is that large."""
    best = None
    for name, (w, h, _) in SENSORS.items():
        if w >= width and h >= height and (best is None or w * h < best[1] * best[2]):
            best = (name, w, h)
    if best is None:
        return None, (int(width), int(height))
    return best[0], (best[1], best[2])
