"""Write the Foxglove layout of the suite (``docs/foxglove/jem_layout.json``).

Built with foxglove-sdk's typed layout classes (``foxglove.layouts``), so the JSON has the
app's own field names. Panels: the 3D view (the arm from ``/robot_description`` and
``/tf``, the measured and desired end-effector poses, and their paths drawn by a user
script), plots of the joint 2 and 3 deflections (output minus motor side, by a user
script), det A and the switching measure (``controller/status``), and the mode
(``controller/mode``) as state transitions.

Usage: ``python docs/scripts/foxglove_layout.py [-o FILE]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from jem_msgs_py import status, topics

NS = topics.DEFAULT_NAMESPACE
JOINT_STATES = topics.resolve(topics.JOINT_STATES, NS)
MOTOR_STATES = topics.resolve(topics.MOTOR_STATES, NS)
STATUS = topics.resolve(topics.STATUS, NS)
MODE = topics.resolve(topics.MODE, NS)
EE_POSE = topics.resolve(topics.EE_POSE, NS)
EE_POSE_DESIRED = topics.resolve(topics.EE_POSE_DESIRED, NS)
DEFLECTION = "/studio_script/jem_deflection"
PATHS = "/studio_script/jem_paths"
OUTPUT = Path(__file__).resolve().parents[1] / "foxglove" / "jem_layout.json"

DEFLECTION_SCRIPT = f"""// Deflection of the flexible joints: output minus motor side [deg].
import {{ Input }} from "./types";

export const inputs = ["{JOINT_STATES}", "{MOTOR_STATES}"];
export const output = "{DEFLECTION}";

type Output = {{ j1: number; j2: number; j3: number }};
let motor: number[] | undefined;

export default function script(
  event: Input<"{JOINT_STATES}"> | Input<"{MOTOR_STATES}">,
): Output | undefined {{
  const position = Array.from(event.message.position as ArrayLike<number>);
  if (event.topic === "{MOTOR_STATES}") {{
    motor = position;
    return undefined;
  }}
  if (motor === undefined) {{
    return undefined;
  }}
  const deg = 180 / Math.PI;
  return {{
    j1: (position[0] - motor[0]) * deg,
    j2: (position[1] - motor[1]) * deg,
    j3: (position[2] - motor[2]) * deg,
  }};
}}
"""

PATHS_SCRIPT = f"""// The end-effector paths so far: measured (red), desired (white).
import {{ Input }} from "./types";
import {{ SceneUpdate }} from "@foxglove/schemas";

export const inputs = ["{EE_POSE}", "{EE_POSE_DESIRED}"];
export const output = "{PATHS}";

const points: Record<string, {{ x: number; y: number; z: number }}[]> = {{}};
const MAX_POINTS = 20000;

export default function script(
  event: Input<"{EE_POSE}"> | Input<"{EE_POSE_DESIRED}">,
): SceneUpdate {{
  const list = (points[event.topic] ??= []);
  const p = event.message.pose.position;
  list.push({{ x: p.x, y: p.y, z: p.z }});
  if (list.length > MAX_POINTS) {{
    list.shift();
  }}
  const strip = (topic: string, r: number, g: number, b: number) => ({{
    type: 0,
    pose: {{ position: {{ x: 0, y: 0, z: 0 }}, orientation: {{ x: 0, y: 0, z: 0, w: 1 }} }},
    thickness: 3,
    scale_invariant: true,
    points: points[topic] ?? [],
    color: {{ r, g, b, a: 1 }},
    colors: [],
    indices: [],
  }});
  return {{
    deletions: [],
    entities: [
      {{
        timestamp: event.message.header.stamp,
        frame_id: "{topics.BASE_FRAME}",
        id: "ee_paths",
        lifetime: {{ sec: 0, nsec: 0 }},
        frame_locked: false,
        metadata: [],
        arrows: [],
        cubes: [],
        spheres: [],
        cylinders: [],
        lines: [strip("{EE_POSE}", 1, 0.2, 0.2), strip("{EE_POSE_DESIRED}", 1, 1, 1)],
        triangles: [],
        texts: [],
        models: [],
      }},
    ],
  }};
}}
"""


def _plot(title: str, series: list[tuple[str, str]], y_label: str) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, id=label) for v, label in series],
            show_legend=True,
            y_axis_label=y_label,
            is_synced=True,
        ),
    )


def layout() -> fl.Layout:
    three_d = fl.ThreeDeePanel(
        title="JEM-RMS/SFA",
        config=fl.ThreeDeeConfig(
            follow_tf=topics.BASE_FRAME,
            follow_mode="follow-none",
            layers={
                "arm": fl.BaseRendererUrdfLayerSettings(
                    layer_id="foxglove.Urdf",
                    instance_id="arm",
                    label="arm (/robot_description)",
                    source_type="topic",
                    topic=topics.ROBOT_DESCRIPTION,
                    control_mode="transforms",
                    visible=True,
                ),
                "grid": fl.BaseRendererGridLayerSettings(
                    layer_id="foxglove.Grid", instance_id="grid", label="grid", visible=True
                ),
            },
            topics={
                EE_POSE: fl.BaseRendererPoseTopicSettings(visible=True, type="axis"),
                EE_POSE_DESIRED: fl.BaseRendererPoseTopicSettings(
                    visible=True, type="arrow", color="#ffffff"
                ),
                PATHS: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            },
        ),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=_plot(
                    "deflection of joints 2 and 3",
                    [(f"{DEFLECTION}.j2", "joint 2"), (f"{DEFLECTION}.j3", "joint 3")],
                    "[deg]",
                )
            ),
            fl.SplitItem(
                content=_plot("det A", [(f"{STATUS}.data[{status.DET_A}]", "det A")], "[-]")
            ),
            fl.SplitItem(
                content=_plot(
                    "switching measure",
                    [(f"{STATUS}.data[{status.MEASURE}]", "measure")],
                    "[-]",
                )
            ),
            fl.SplitItem(
                content=fl.StateTransitionsPanel(
                    title="mode",
                    config=fl.StateTransitionsConfig(
                        paths=[fl.StateTransitionsSeries(value=f"{MODE}.data", label="mode")],
                        is_synced=True,
                    ),
                )
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=three_d),
                fl.SplitItem(proportion=2, content=plots),
            ],
        ),
        user_scripts={
            "deflection": fl.UserScript(name="jem deflection", source_code=DEFLECTION_SCRIPT),
            "paths": fl.UserScript(name="jem end-effector paths", source_code=PATHS_SCRIPT),
        },
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=OUTPUT, help="layout file")
    args = parser.parse_args(argv)
    text = json.dumps(json.loads(layout().to_json()), indent=2) + "\n"
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
