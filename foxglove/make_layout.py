"""Writes ``foxglove/sherlearn_layout.json``: a Foxglove layout for a ``sherlearn record`` log.

    python foxglove/make_layout.py          # rewrites the layout beside this file

Panels (Foxglove's app: Layouts -> Import from file; Lichtblick reads the same format):

- Plot "sclera force": |F_s| of both tools (``/right/sclera_force.norm_mN``, ``/left/...``) with
  reference lines at 100 mN (the AFC activation threshold T_s) and 120 mN (the safe limit). A
  plot series whose path is a number is drawn as a horizontal line at that value.
- Plot "safety": barrier and AFC activity, fault codes per arm (``/safety``).
- 3D: the frames on ``/tf`` (world, both bases and tool tips, the eye, the microscope), seen
  from above the eye, millimetre-sized axes.
- Image: the microscope (``/microscope/image``, logged with ``sherlearn record --video``).
- Log: ``/log`` (episode starts and ends, safety faults, force-limit crossings).

The panel configs use the field names of the Foxglove SDK's layout classes
(``foxglove.layouts``: ``PlotConfig``, ``ThreeDeeConfig``, ``ImageConfig``, ``LogConfig``);
``tests/test_foxglove_mcap.py`` checks them against those classes and every path against a
recorded log.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

OUT = Path(__file__).with_name("sherlearn_layout.json")
THRESHOLD_MN = 100.0  # T_s, DESIGN.md section 2
LIMIT_MN = 120.0
RIGHT, LEFT = "#1f77b4", "#d62728"


def _series(value: str, label: str, color: str, **kw: Any) -> dict[str, Any]:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime",
            "label": label, "color": color, **kw}


def _plot(title: str, paths: list[dict[str, Any]], **kw: Any) -> dict[str, Any]:
    return {"foxglovePanelTitle": title, "paths": paths, "showLegend": True,
            "legendDisplay": "floating", "floatingLegendPosition": "top-left",
            "showXAxisLabels": True, "showYAxisLabels": True, "isSynced": True,
            "xAxisVal": "timestamp", **kw}


def layout() -> dict[str, Any]:
    sclera = _plot("sclera force |F_s| [mN]", [
        _series("/right/sclera_force.norm_mN", "right (SHER 2.1, dominant)", RIGHT),
        _series("/left/sclera_force.norm_mN", "left (SHER 2.0)", LEFT),
        _series(f"{THRESHOLD_MN:g}", f"{THRESHOLD_MN:g} mN: AFC threshold T_s", "#ff7f0e",
                lineStyle="dashed"),
        _series(f"{LIMIT_MN:g}", f"{LIMIT_MN:g} mN: safe limit", "#000000",
                lineStyle="dashed"),
    ], minYValue=0, maxYValue=150, yAxisLabel="mN")
    safety = _plot("safety layer", [
        _series("/safety.barrier_active.right", "barrier right", RIGHT),
        _series("/safety.barrier_active.left", "barrier left", LEFT),
        _series("/safety.afc_active.right_x", "AFC right x", RIGHT, lineStyle="dotted"),
        _series("/safety.afc_active.left_x", "AFC left x", LEFT, lineStyle="dotted"),
        _series("/safety.fault.right", "fault code right", "#9467bd"),
        _series("/safety.fault.left", "fault code left", "#8c564b"),
    ], minYValue=0, maxYValue=5.5)
    three_d = {
        "foxglovePanelTitle": "tools and eye (/tf)",
        "followTf": "world", "followMode": "follow-pose",
        "scene": {"transforms": {"showLabel": True, "labelSize": 0.001, "axisSize": 0.003,
                                 "lineWidth": 0.0002, "enablePreloading": True}},
        "cameraState": {"distance": 0.09, "perspective": True, "phi": 55.0,
                        "thetaOffset": 30.0, "target": [0.0, 0.0, 0.0],
                        "targetOffset": [0.0, 0.0, 0.0],
                        "targetOrientation": [0.0, 0.0, 0.0, 1.0],
                        "fovy": 45.0, "near": 0.0005, "far": 10.0},
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "world",
                            "size": 0.04, "divisions": 8, "lineWidth": 0.5,
                            "color": "#248eff80", "position": [0.0, 0.0, -0.012],
                            "rotation": [0.0, 0.0, 0.0]}},
        "topics": {"/tf": {"visible": True}},
    }
    image = {"foxglovePanelTitle": "microscope", "imageMode": {
        "imageTopic": "/microscope/image"}}
    log = {"foxglovePanelTitle": "log", "searchTerms": [], "minLogLevel": 1,
           "topicToRender": "/log"}
    return {
        "configById": {"Plot!sclera": sclera, "Plot!safety": safety, "3D!scene": three_d,
                       "Image!microscope": image, "RosOut!log": log},
        "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
        "playbackConfig": {"speed": 1.0},
        "layout": {
            "direction": "row", "splitPercentage": 55,
            "first": {"direction": "column", "splitPercentage": 60,
                      "first": "Plot!sclera",
                      "second": {"direction": "column", "first": "Plot!safety",
                                 "second": "RosOut!log"}},
            "second": {"direction": "column", "splitPercentage": 50,
                       "first": "3D!scene", "second": "Image!microscope"},
        },
    }


def main() -> None:
    OUT.write_text(json.dumps(layout(), indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
