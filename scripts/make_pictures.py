"""Regenerate the pictures of the README and docs/ in scripts/pictures/ from real runs.

    pip install -e ".[plots]"     # matplotlib, for the figure plots
    python scripts/make_pictures.py

* scene.png: a MuJoCo frame of model/scene.xml rendered headless (MUJOCO_GL=egl);
* fig5.png ... fig8.png: the paper's figures 5-8 from `paper` fidelity runs, ABSMC and PID
  on the same axes: position with y_d, PID error [mm], ABSMC error [um];
* viewer.png, viewer_fig6.png, viewer_boom.png (with --viewer): the rerun viewer on the
  recordings of :data:`VIEWER_SHOTS`' commands, on a virtual screen. Needs
  `apt-get install xvfb mesa-vulkan-drivers` (and xdotool to park the pointer);
* viewer_live.png (with --viewer): a headless viewer while :data:`LIVE_SHOT`'s run streams to
  it;
* duty_cycle.png (only, with --duty-cycle): the one-hour duty cycle's temperatures.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")        # before mujoco is imported

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from twin.experiments import paper  # noqa: E402
from twin.physics.physics_model import model_path  # noqa: E402

OUT = Path(__file__).resolve().parent / "pictures"


def render_scene(path: Path) -> None:
    m = mujoco.MjModel.from_xml_path(str(model_path("scene.xml")))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(m, cam)
    cam.lookat[:] = [0.5, -0.12, 0.15]
    cam.distance, cam.azimuth, cam.elevation = 1.5, -120.0, -25.0
    with mujoco.Renderer(m, height=360, width=640) as r:
        r.update_scene(d, camera=cam)
        img = r.render()
    plt.imsave(path, img)


def render_boom(path: Path, angle_deg: float = 25.0) -> None:
    """model/boom_scene.xml with the boom at ``angle_deg``, the payload on the hook."""
    from twin.physics.boom import BoomGeometry, set_pose
    m = mujoco.MjModel.from_xml_path(str(model_path("boom_scene.xml")))
    d = mujoco.MjData(m)
    g = BoomGeometry.of(m)
    set_pose(m, d, g, g.length(np.radians(angle_deg)) - g.l_min)
    mujoco.mj_kinematics(m, d)
    adr = int(m.joint("payload").qposadr[0])
    d.qpos[adr:adr + 3] = d.site("hook").xpos
    d.qpos[adr + 3:adr + 7] = d.body("boom").xquat
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(m, cam)
    cam.lookat[:] = [0.9, 0.0, 1.0]
    cam.distance, cam.azimuth, cam.elevation = 3.6, -110.0, -12.0
    with mujoco.Renderer(m, height=360, width=640) as r:
        r.update_scene(d, camera=cam)
        img = r.render()
    plt.imsave(path, img)


COLORS = {"absmc": "tab:red", "pid": "tab:blue", "p-ff": "tab:orange", "pi-ad": "tab:green"}


def plot_figure(path: Path, figure: int, cases: tuple[str, ...], traces: paper.Traces) -> None:
    fig, axes = plt.subplots(3, len(cases), figsize=(5.2 * len(cases), 6.4), sharex=True,
                             squeeze=False)
    for j, case in enumerate(cases):
        a = traces.data[(case, "absmc")]
        load = case.split("-")[-1].upper() if case.endswith(("f1", "f2")) else "no load"
        ax = axes[0][j]
        ax.plot(a["t"], a["y_d"] * 1e3, color="0.6", lw=3, label="y_d")
        for ctl, color in COLORS.items():
            tr = traces.data[(case, ctl)]
            ax.plot(tr["t"], tr["x"] * 1e3, color=color, lw=1, label=ctl)
        ax.set_title(f"Fig. {figure}, {case} ({load})", fontsize=10)
        ax.set_ylabel("position [mm]")
        ax.legend(fontsize=8, loc="upper right")
        for ctl in ("pid", "p-ff"):
            tr = traces.data[(case, ctl)]
            axes[1][j].plot(tr["t"], tr["e"] * 1e3, color=COLORS[ctl], lw=1, label=ctl)
        axes[1][j].set_ylabel("error [mm]")
        axes[1][j].legend(fontsize=8, loc="upper right")
        for ctl in ("absmc", "pi-ad"):
            tr = traces.data[(case, ctl)]
            axes[2][j].plot(tr["t"], tr["e"] * 1e6, color=COLORS[ctl], lw=0.6, label=ctl)
        axes[2][j].set_ylabel("error [µm]")
        axes[2][j].legend(fontsize=8, loc="upper right")
        axes[2][j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


#: The README's and docs' viewer screenshots: (picture, the commands printed next to it, run
#: in an empty folder). The last command opens the viewer; the screenshot adds only
#: ``--window-size 1600x1000 --screenshot-to <file>`` to it. tests/test_docs_examples.py checks
#: that docs/usage.md prints each command.
VIEWER_SHOTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("viewer.png", ("ddh-twin run simple-sine-f1 --set fidelity=full "
                    "--set controller.projection=true --rrd run.rrd", "rerun run.rrd")),
    ("viewer_fig6.png", ("ddh-twin paper --fidelity paper --rrd-dir figures",
                         "rerun figures/fig6_paper.rrd")),
    ("viewer_boom.png", ("ddh-twin run boom-pick --controller p-ff --rrd boom.rrd",
                         "rerun boom.rrd")),
    ("viewer_bode.png", ("ddh-twin analyze frequency simple-sine --controller pi-ad "
                         "--rrd bode.rrd", "rerun bode.rrd")),
    ("viewer_replay.png", ("ddh-twin replay docs/examples/rig_log.csv open-loop-step "
                           "--set fidelity=paper --rrd replay.rrd", "rerun replay.rrd")),
    ("viewer_energy.png", ("ddh-twin analyze energy simple-sine-f1 --set fidelity=full "
                           "--rrd energy.rrd", "rerun energy.rrd")),
    ("viewer_sweep.png", ("ddh-twin sweep docs/examples/mass_sweep.toml --rrd-dir runs",
                          "rerun runs/run00001.rrd")),
)


#: The live-viewing screenshot: a viewer started first (headless here), then a run streaming to
#: it; the screenshot is taken while the run goes. tests/test_docs_examples.py checks
#: docs/usage.md prints both commands.
LIVE_SHOT: tuple[str, tuple[str, ...]] = (
    "viewer_live.png", ("rerun --port 9877",
                        "ddh-twin run simple-sine-f1 --set fidelity=full "
                        "--set controller.projection=true --set duration_s=200 "
                        "--connect rerun+http://127.0.0.1:9877/proxy"))


def save_picture(shot: Path, path: Path, size: tuple[int, int]) -> None:
    """A viewer screenshot (2x on this virtual screen) at ``size`` pixels, 256 colours."""
    from PIL import Image
    img = Image.open(shot).convert("RGB").resize(size, Image.LANCZOS)
    img.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)


def live_screenshot(out: Path, after_s: float = 4.0) -> None:
    """:data:`LIVE_SHOT`: a headless rerun viewer (its SDK's ViewerClient, software Vulkan),
    the run streaming to it, a screenshot ``after_s`` seconds into the run (while it goes)."""
    import shlex

    from rerun.experimental import ViewerClient

    bin_dir = Path(sys.executable).parent
    name, (viewer_cmd, run_cmd) = LIVE_SHOT
    port = int(viewer_cmd.split("--port")[1].split()[0])
    xdg = Path(tempfile.mkdtemp())                 # the viewer wants a runtime folder
    os.environ.setdefault("XDG_RUNTIME_DIR", str(xdg))
    viewer = ViewerClient.spawn(headless=True, port=port, hide_welcome_screen=True,
                                executable_path=str(bin_dir / "rerun"))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            argv = shlex.split(run_cmd)
            argv[0] = str(bin_dir / argv[0])
            run = subprocess.Popen(argv, cwd=tmp, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
            time.sleep(after_s)
            if run.poll() is not None:
                raise RuntimeError(f"the run ended within {after_s} s: no live picture")
            shot = Path(tmp) / "shot.png"
            viewer.save_screenshot(str(shot))
            run.wait(timeout=900)
            save_picture(shot, out / name, (1600, 900))
        print(f"wrote {out / name}")
    finally:
        viewer.quit()


def pointer_off(display: str, x: int = 300, y: int = 12) -> None:
    """Move the virtual screen's pointer to (x, y), the menu bar (Xvfb starts it at the
    centre, over a plot, where the viewer would draw a tooltip into the picture): libX11's
    XWarpPointer through ctypes."""
    import ctypes
    import ctypes.util
    lib = ctypes.util.find_library("X11")
    if lib is None:
        return
    x11 = ctypes.cdll.LoadLibrary(lib)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XWarpPointer.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_int,
                                 ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_int]
    x11.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = x11.XOpenDisplay(display.encode())
    if not dpy:
        return
    x11.XWarpPointer(dpy, 0, x11.XDefaultRootWindow(dpy), 0, 0, 0, 0, x, y)
    x11.XSync(dpy, 0)
    x11.XCloseDisplay(dpy)


def viewer_screenshots(out: Path, display: str = ":97", only: str | None = None) -> None:
    """Run each of :data:`VIEWER_SHOTS`' commands (or only the picture named ``only``) in a
    new folder, open the recording in the rerun viewer on a virtual screen (Xvfb, software
    Vulkan), save the screenshot."""
    import shlex
    import shutil

    bin_dir = Path(sys.executable).parent
    xvfb = subprocess.Popen(["Xvfb", display, "-noreset", "-screen", "0", "1600x1000x24",
                             "-nolisten", "tcp"],          # (-noreset: the pointer stays put)
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        sock = Path("/tmp/.X11-unix") / f"X{display.lstrip(':')}"
        for _ in range(100):
            if sock.exists():
                break
            time.sleep(0.1)
        for name, commands in VIEWER_SHOTS:
            if only is not None and name != only:
                continue
            with tempfile.TemporaryDirectory() as tmp:
                xdg = Path(tmp) / "xdg"
                xdg.mkdir(mode=0o700)
                shutil.copytree(OUT.parent.parent / "docs" / "examples",   # the docs' inputs
                                Path(tmp) / "docs" / "examples")
                env = {**os.environ, "DISPLAY": display, "XDG_RUNTIME_DIR": str(xdg),
                       "WGPU_BACKEND": os.environ.get("WGPU_BACKEND", "vulkan")}
                pointer_off(display)                   # the pointer off the plots (no tooltip)
                shot = Path(tmp) / "shot.png"
                for i, command in enumerate(commands):
                    argv = shlex.split(command)
                    argv[0] = str(bin_dir / argv[0])
                    if i == len(commands) - 1:
                        argv[1:1] = ["--window-size", "1600x1000", "--screenshot-to", str(shot)]
                    subprocess.run(argv, check=True, cwd=tmp, env=env, capture_output=True,
                                   timeout=900)
                save_picture(shot, out / name, (1600, 1000))
            print(f"wrote {out / name}")
    finally:
        xvfb.terminate()


def duty_cycle(path: Path) -> None:
    """The shipped one-hour duty cycle with the thermal twin on: the oil's and the winding's
    temperatures, and the heat into the oil with the viscosity ratio, over the hour (its rows
    written to a file block by block: the run holds none)."""
    from twin import scenario
    from twin.physics.thermal import HEAT_LINES
    from twin.record.rowfile import RowFile
    from twin.scenario import assembly
    with tempfile.TemporaryDirectory() as tmp:
        rows_path = Path(tmp) / "rows.npy"
        _, m = assembly.execute(scenario.load("duty-cycle-hour"), rows_to=RowFile(rows_path))
        rows = np.load(rows_path)
        t_min = rows["t"] / 60.0
        heat = sum(rows[name] for name in HEAT_LINES)
        power = np.gradient(heat, rows["t"])
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
        top.plot(t_min, rows["T_oil_C"], color="#e68c1e", label="oil (and housing)")
        top.plot(t_min, rows["T_winding_C"], color="#dc3c32", label="motor winding")
        top.axhline(155.0, color="#dc3c32", lw=0.8, ls="--", label="winding limit (class F)")
        top.set_ylabel("temperature [degC]")
        top.legend(loc="center right", fontsize=8)
        top.set_title("duty-cycle-hour: the paper's cycle under F1 for an hour, tuned pi-ad, "
                      "full fidelity", fontsize=9)
        window = 200                                    # 20 s: one work cycle
        kernel = np.ones(window) / window
        bottom.plot(t_min[window - 1:], np.convolve(power, kernel, mode="valid"),
                    color="#3c6edc", label="heat into the oil, per cycle [W]")
        bottom.set_ylabel("heat [W]")
        bottom.set_xlabel("time [min]")
        ratio = bottom.twinx()
        from twin.physics.thermal import viscosity_ratio
        th = scenario.load("duty-cycle-hour").true_plant.thermal
        ratio.plot(t_min, [viscosity_ratio(th, float(t)) for t in rows["T_oil_C"]],
                   color="#969696", label="viscosity / its 40 degC value")
        ratio.set_ylabel("viscosity ratio")
        bottom.legend(loc="upper left", fontsize=8)
        ratio.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
    print(f"  oil {m['oil_temperature_end_C']:.1f} degC, winding "
          f"{m['winding_temperature_max_C']:.1f} degC after the hour")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--viewer", action="store_true",
                    help="also make the viewer screenshots (needs Xvfb)")
    ap.add_argument("--duty-cycle", action="store_true",
                    help="only the one-hour duty cycle's temperatures (duty_cycle.png)")
    ap.add_argument("--only", metavar="PICTURE",
                    help="only this viewer screenshot, e.g. viewer_replay.png (needs Xvfb)")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if args.only:
        names = [n for n, _ in VIEWER_SHOTS] + [LIVE_SHOT[0]]
        if args.only not in names:
            ap.error(f"--only {args.only}: allowed: {', '.join(names)}")
        if args.only == LIVE_SHOT[0]:
            live_screenshot(OUT)
        else:
            viewer_screenshots(OUT, only=args.only)
        return
    if args.duty_cycle:
        duty_cycle(OUT / "duty_cycle.png")
        print(f"wrote {OUT / 'duty_cycle.png'}")
        return
    if args.viewer:
        viewer_screenshots(OUT)
        live_screenshot(OUT)
    render_scene(OUT / "scene.png")
    print(f"wrote {OUT / 'scene.png'}")
    render_boom(OUT / "boom.png")
    print(f"wrote {OUT / 'boom.png'}")
    traces = paper.Traces(rate_hz=200.0)
    for case in paper.CASES:
        for ctl in paper.CONTROLLERS:
            paper.run_case(case, ctl, "paper", on_result=traces)
    for figure, cases in paper.FIGURES.items():
        plot_figure(OUT / f"fig{figure}.png", figure, cases, traces)
        print(f"wrote {OUT / f'fig{figure}.png'}")


if __name__ == "__main__":
    main()
