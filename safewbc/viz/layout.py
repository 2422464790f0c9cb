"""The Foxglove layout shipped for a robot (`deploy/foxglove/<robot>-layout.json`), built with
foxglove-sdk's layout classes so that Foxglove reads it as its own.

Left: the 3D panel (the logged geometry, transforms and the monitor's overlay, `viz/*`) over the
services' logs (`viz/log`). Right, stacked: every barrier h of the robot's experiments as the
monitor measures it (h >= 0 is safe) with the monitor's violation limit, the ZMP and friction
margins with theirs, the controller's tick time, the gateway's mode and the monitor's
verdict (state transitions), and the e-stops. Regenerate with
`python -m safewbc.viz.layout [robot]` (a test checks that the shipped file is current and that
every path names a channel and a field the log carries).
"""

from __future__ import annotations

import sys
from pathlib import Path

from foxglove import layouts as fl

from schemas import key

DEPLOY = Path(__file__).resolve().parents[2] / "deploy" / "foxglove"


def barrier_names(robot: str) -> list[str]:
    """Every barrier of the registered experiments on `robot`, in registry order, once."""
    from ..experiments import EXPERIMENTS, RunSetup, make_config

    names: list[str] = []
    for name in EXPERIMENTS:
        for spec in RunSetup.of(make_config(name, [], robot=robot)).specs:
            if spec.name not in names:
                names.append(spec.name)
    return names


def message_paths(robot: str, barriers: list[str]) -> dict[str, list[str]]:
    """Panel title -> the message paths it plots (also what the test checks against a log)."""
    status, diag, gateway = (
        key(robot, "safety/status"),
        key(robot, "diagnostics"),
        key(robot, "gateway/status"),
    )
    return {
        "barrier h (measured; >= 0 is safe; below the limit: a violation)": [
            *(f"{status}.barriers.{b}" for b in barriers),
            f"{status}.limits.barrier",
        ],
        "ZMP and friction margins, their limits": [
            f"{status}.zmp_margin",
            f"{status}.friction_margin",
            f"{status}.limits.zmp_margin",
            f"{status}.limits.friction_margin",
        ],
        "controller tick, us": [f"{diag}.timings_us.total", f"{diag}.timings_us.solve"],
        "gateway mode, monitor verdict": [f"{gateway}.mode", f"{status}.ok"],
        "e-stops": [f"{key(robot, 'safety/estop')}.reason"],
    }


def layout(robot: str, barriers: list[str]) -> fl.Layout:
    paths = message_paths(robot, barriers)
    viz = {
        key(robot, t): fl.BaseRendererSceneUpdateTopicSettings(visible=True)
        for t in ("viz/scene", "viz/safety")
    }
    three_d = fl.ThreeDeePanel(
        title=f"{robot}: geometry, transforms, the monitor's view",
        config=fl.ThreeDeeConfig(
            follow_tf="pelvis",
            topics=viz,
        ),
    )
    plots = []
    for title, series in paths.items():
        if title.startswith(("gateway", "e-stops")):
            panel = fl.StateTransitionsPanel(
                title=title,
                config=fl.StateTransitionsConfig(
                    paths=[fl.StateTransitionsSeries(value=p, label=p.rsplit(".", 1)[-1]) for p in series]
                ),
            )
        else:
            panel = fl.PlotPanel(
                title=title,
                config=fl.PlotConfig(
                    paths=[fl.PlotSeries(value=p, label=p.rsplit(".", 1)[-1], enabled=True) for p in series],
                    show_legend=True,
                ),
            )
        plots.append(fl.StackItem(panel=panel, size=1.0))
    logs = fl.LogPanel(
        title="service logs",
        config=fl.LogConfig(topic_to_render=key(robot, "viz/log"), show_name=True, show_source_location=True),
    )
    left = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=0.75, content=three_d), fl.SplitItem(proportion=0.25, content=logs)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=0.55, content=left),
                fl.SplitItem(proportion=0.45, content=fl.StackContainer(panels=plots)),
            ],
        )
    )


def shipped_path(robot: str) -> Path:
    return DEPLOY / f"{robot}-layout.json"


def layout_json(robot: str) -> str:
    return layout(robot, barrier_names(robot)).to_json() + "\n"


def main(argv: list[str]) -> int:
    robot = argv[0] if argv else "g1"
    path = shipped_path(robot)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layout_json(robot))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
