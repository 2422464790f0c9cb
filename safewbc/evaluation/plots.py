"""PNG plots of actual (MuJoCo) vs reference task outputs: the counterparts of paper Figs. 7-8."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import Recorder  # noqa: E402


def _series(rec: Recorder, attr: str) -> np.ndarray:
    return np.array([getattr(s, attr) for s in rec.samples])


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _tracking_figure(t, actual, ref, labels, title, unit, path: Path) -> Path:
    n = actual.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(t, actual[:, i], "b-", lw=1.2, label="actual (MuJoCo)")
        ax.plot(t, ref[:, i], "r--", lw=1.2, label="reference")
        ax.set_ylabel(f"{labels[i]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def _barrier_figure(rec: Recorder, t, path: Path, scenario: str) -> Path:
    """Measured h(x(t)) of every barrier against the safe-set boundary h = 0 (Figs. 9, 12)."""
    n = len(rec.specs)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, squeeze=False)
    for ax, spec in zip(axes[:, 0], rec.specs):
        h = np.array([s.barrier_h.get(spec.name, np.nan) for s in rec.samples])
        label = f"{spec.name} ({'enforced' if spec.enforce else 'observed'})"
        style = "b-" if spec.enforce else "g-"
        if spec.type == "frame_position":  # plot the position itself against its threshold (Fig. 9)
            limit = spec.max if spec.max is not None else spec.min
            y = limit - h if spec.max is not None else limit + h
            ax.plot(t, y, style, lw=1.2, label=label)
            ax.axhline(limit, color="r", ls="--", lw=1, label=f"threshold {limit:g} m")
            ax.set_ylabel(f"{spec.frame} {spec.axis} [m]\n(in {spec.relative_to or 'world'})", fontsize=8)
        else:
            ax.plot(t, h, style, lw=1.2, label=label)
            ax.axhline(0.0, color="r", ls="--", lw=1, label="boundary h = 0")
            ax.set_ylabel("h (MuJoCo)")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(f"{scenario}: barrier values measured in MuJoCo")
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def _swing_figures(rec: Recorder, swing: list, out_dir: Path, scenario: str) -> list[Path]:
    """Fig. 11: swing-foot position vs its reference (world); Fig. 12: the lateral distance from
    the stance foot y_sw, measured and referenced, against the clearance boundary d."""
    from .metrics import lateral_from_stance

    ts = np.array([s.t for s in swing])
    pos = np.array([s.swing["pos"] for s in swing])
    ref = np.array([s.swing["ref"] for s in swing])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.6), sharex=True)
    for i, name in enumerate("xyz"):
        axes[i].plot(ts, pos[:, i], "b.", ms=1.5, label="actual (MuJoCo)")
        axes[i].plot(ts, ref[:, i], "r.", ms=1.0, label="reference")
        axes[i].set_ylabel(f"swing {name} [m]")
        axes[i].grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{scenario}: swing-foot position in single support (Fig. 11)")
    axes[-1].set_xlabel("time [s]")
    paths = [_save(fig, out_dir / "swing_foot.png")]
    spec = next((sp for sp in rec.specs if sp.type == "swing_clearance"), None)
    if spec is not None:
        y = [lateral_from_stance(s.swing, s.swing["pos"]) for s in swing]
        yr = [lateral_from_stance(s.swing, s.swing["ref"]) for s in swing]
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(ts, y, "b.", ms=1.5, label="y_sw measured (MuJoCo)")
        ax.plot(ts, yr, "r.", ms=1.0, label="y_sw reference (ALIP planner)")
        ax.axhline(spec.min, color="k", ls="--", lw=1, label=f"boundary d = {spec.min:g} m")
        ax.set_ylabel("swing foot lateral\nfrom stance [m]")
        ax.set_xlabel("time [s]")
        ax.set_title(
            f"{scenario}: swing clearance h = y_sw - d, "
            f"{'enforced' if spec.enforce else 'observed only'} (Fig. 12)"
        )
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        paths.append(_save(fig, out_dir / "swing_clearance.png"))
    return paths


def write_plots(rec: Recorder, out_dir: Path, scenario: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    if not rec.samples:  # the run ended before the settling time: nothing to plot
        print(f"plots: no samples after the {rec.settle_s} s settling time, no plots written")
        return []
    t = _series(rec, "t")
    paths = [
        _tracking_figure(
            t,
            _series(rec, "com"),
            _series(rec, "com_ref"),
            ["x", "y", "z"],
            f"{scenario}: CoM position",
            "m",
            out_dir / "com.png",
        ),
        _tracking_figure(
            t,
            _series(rec, "torso"),
            _series(rec, "torso_ref"),
            ["yaw", "pitch", "roll"],
            f"{scenario}: torso Euler ZYX",
            "rad",
            out_dir / "torso.png",
        ),
    ]
    arms, arms_ref = _series(rec, "arms"), _series(rec, "arms_ref")
    if arms.size:
        names = rec.desc.arm_joints
        moving = [i for i in range(arms_ref.shape[1]) if np.ptp(arms_ref[:, i]) > 1e-6][:4] or list(
            range(min(4, arms.shape[1]))
        )
        short = [names[i].replace("_joint", "") for i in moving]
        paths.append(
            _tracking_figure(
                t,
                arms[:, moving],
                arms_ref[:, moving],
                short,
                f"{scenario}: arm joints (Fig. 10)",
                "rad",
                out_dir / "arms.png",
            )
        )
    if rec.specs:
        paths.append(_barrier_figure(rec, t, out_dir / "barriers.png", scenario))
    swing = [s for s in rec.samples if s.swing is not None]
    if swing:
        paths.extend(_swing_figures(rec, swing, out_dir, scenario))
    fig, ax = plt.subplots(figsize=(8, 2.5))
    ax.plot(t, _series(rec, "zmp_margin"), "k-", lw=1)
    ax.axhline(0, color="r", ls="--")
    ax.set_ylabel("ZMP margin [m]")
    ax.set_xlabel("time [s]")
    ax.set_title(f"{scenario}: measured ZMP distance to the support polygon boundary (> 0 inside)")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / "zmp_margin.png"))
    return paths
