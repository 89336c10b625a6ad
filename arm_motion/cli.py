"""``arm-motion``: run the suite, compare with the paper, and quick model checks.

User mistakes (a bad file, an unknown scenario, an unreachable pose) are one line on stderr
and exit code 2; a failed run is exit code 1 with the failing node's last log lines.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

import numpy as np

from arm_loop.settings import HOLDS
from arm_motion import orchestrator
from arm_ros.params import yaml_text


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    def flag(name: str, help: str, **kwargs):
        param = orchestrator.flag_parameter(name)
        node, key = orchestrator.FLAGS[name]
        parser.add_argument(f"--{name.replace('_', '-')}", default=None,
                            choices=param.choices or None,
                            help=f"{help}; sets {node}.{key} (default: the parameter file's, "
                                 f"else {yaml_text(param.default)})", **kwargs)
    flag("scenario", "scenario name in config/scenarios/ or a YAML file")
    flag("controller", "control law: computed torque (ctc) or PD plus gravity (pdg)")
    flag("spline", "cubic spline end conditions (clamped: at rest at both ends)")
    flag("mode", "lockstep (deterministic) or realtime (wall clock at rate_hz)")
    flag("robot", "plant's robot description YAML (and the controller's model, unless "
         "--controller-robot or the file names one)", metavar="FILE")
    flag("controller_robot", "controller's model, e.g. a wrong one on purpose", metavar="FILE")
    flag("points_per_segment", "Cartesian via points per segment", type=int, metavar="N")
    flag("duration", "sim time to run, s (0: the scenario's planned duration)", type=float,
         metavar="S")
    parser.add_argument("--transport", default="dds", choices=orchestrator.TRANSPORTS,
                        help="dds: three node processes and a recorder; inproc: the same cores "
                             "in this process, no DDS and no bag")
    parser.add_argument("--hold", default="zoh", choices=HOLDS,
                        help="zoh: torque held over each period (the nodes); continuous: the law "
                             "at every integrator stage, as the paper's Simulink (inproc only)")
    parser.add_argument("--gains", metavar="FILE",
                        help="ROS parameter YAML (default config/gains.yaml; a relative path "
                             "against config/ if the file is there, else the working "
                             "directory). Precedence: a flag given here, then this file, then "
                             "the schema's default; a flag that overrides the file says so")
    parser.add_argument("--out", metavar="DIR",
                        help="output directory (default runs/<scenario>-<controller>-<time>/)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots and arm.gif")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--view", action="store_true",
                        help="watch it in the browser: a live 3D view while it runs, then its "
                             "replay, on the same URL until Ctrl-C (arm-motion view)")
    parser.add_argument("--view-port", type=int, default=8080, metavar="N",
                        help="port of --view (default 8080)")
    parser.add_argument("--view-host", default="127.0.0.1", metavar="ADDR",
                        help="address of --view (default 127.0.0.1: this machine only)")
    _add_interfaces_argument(parser)


def _add_interfaces_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dds-interfaces", metavar="WHICH",
                        help="network interfaces of every node's DDS: loopback (default: no "
                             "other host can reach the suite), all, or a comma list of this "
                             "machine's IPv4 addresses; sets ARM_MOTION_DDS_INTERFACES")


def _select_interfaces(args) -> None:
    """--dds-interfaces: checked here (one line and exit 2 if wrong), then handed to every
    node through the environment the orchestrator gives its children."""
    from arm_ros.transport import INTERFACES_VARIABLE, parse_interfaces
    value = getattr(args, "dds_interfaces", None)
    if value is not None:
        parse_interfaces(value)
        os.environ[INTERFACES_VARIABLE] = value


def _options(args) -> orchestrator.RunOptions:
    return orchestrator.RunOptions(
        **{flag: getattr(args, flag) for flag in orchestrator.FLAGS},
        transport=args.transport, gains=args.gains, out=args.out, progress=not args.quiet, plots=not args.no_plots, hold=args.hold,
        view_port=args.view_port if getattr(args, "view", False) else None,
        view_host=getattr(args, "view_host", "127.0.0.1"))


def _cmd_run(args) -> int:
    result = orchestrator.run(_options(args))
    m = result.metrics
    print(f"{m['run']['scenario']} {m['run']['controller'].upper()} ({m['run']['spline']}, "
          f"{m['run']['mode']}, {m['run']['transport']}): {m['samples']} samples")
    print("  RMS error deg   " + " ".join(f"{x:.2e}" for x in m["rms_error_deg"]))
    print("  final error deg " + " ".join(f"{x:.2e}" for x in m["final_error_deg"]))
    print("  max torque N m  " + " ".join(f"{x:.2f}" for x in m["max_abs_torque_nm"]))
    print(f"  output: {result.out_dir}/ (metrics.json, report.md"
          f"{', bag/' if result.bag else ''}{', plots' if result.plots else ''})")
    if args.view and result.bag is not None:
        from arm_motion import view
        return view.serve("replay", run_dir=str(result.out_dir), host=args.view_host,
                          port=args.view_port)
    return 0


def _cmd_compare(args) -> int:
    from arm_motion.compare import compare
    report = compare(out=args.out, transport=args.transport, mode=args.mode,
                     progress=not args.quiet, plots=not args.no_plots)
    print(report.tables)
    print(f"report and plots: {report.path}")
    return 0


def _cmd_sweep(args) -> int:
    import arm_sweep as sweep
    if args.target[0] == "report" and len(args.target) == 2:
        for path in sweep.report(args.target[1]):
            print(path)
        return 0
    if len(args.target) != 1:
        raise ValueError("sweep: expected SPEC.yaml --out DIR, or report DIR")
    if not args.out:
        raise ValueError("sweep: --out DIR: expected the output directory")
    if args.workers is not None and args.workers < 0:
        raise ValueError(f"sweep: --workers: expected an integer >= 0, got {args.workers}")
    client = None
    if args.scheduler is not None:
        from dask.distributed import Client
        client = Client(args.scheduler, timeout="30s")
    try:
        summary = sweep.sweep(args.target[0], args.out, client=client, workers=args.workers,
                              resume=args.resume, progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    print(f"{summary.done} runs done ({summary.skipped} already there), {summary.diverged} "
          f"diverged, {summary.failed} failed, in {summary.tasks} tasks: "
          f"{summary.out / sweep.RESULTS}")
    return 0


def _robot(path):
    from arm_model import Robot
    return Robot.from_yaml(path) if path else Robot.default()


def _cmd_fk(args) -> int:
    robot = _robot(args.robot)
    q = np.asarray(args.q, dtype=float)
    if q.size != robot.n:
        raise ValueError(f"fk: expected {robot.n} joint values, got {q.size}")
    pose = robot.fkine(q if args.rad else np.radians(q))
    import warnings

    from scipy.spatial.transform import Rotation
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # scipy warns of gimbal lock: said below, in one line
        zyz = np.degrees(Rotation.from_matrix(pose[:3, :3]).as_euler("ZYZ"))
    print("position m     " + " ".join(f"{x:.6f}" for x in pose[:3, 3]))
    print("zyz deg        " + " ".join(f"{x:.4f}" for x in zyz))
    if any("Gimbal lock" in str(w.message) for w in caught):
        print("note: the flange z axis is along the base z axis (second angle 0 or 180 deg), so "
              "only the sum (or difference) of the first and third is defined; the third is "
              "given as 0")
    print("rotation\n" + "\n".join("  " + " ".join(f"{x:9.6f}" for x in row)
                                   for row in pose[:3, :3]))
    return 0


def _cmd_ik(args) -> int:
    from scipy.spatial.transform import Rotation
    robot = _robot(args.robot)
    pose = np.eye(4)
    pose[:3, 3] = [args.x, args.y, args.z]
    pose[:3, :3] = Rotation.from_euler("ZYZ", np.radians(args.zyz_deg)).as_matrix()
    seed = None if args.seed_deg is None else np.radians(args.seed_deg)
    if seed is not None and seed.size != robot.n:
        raise ValueError(f"ik: --seed-deg expects {robot.n} values, got {seed.size}")
    q = robot.ikine(pose, seed)
    print("q deg " + " ".join(f"{x:.6f}" for x in np.degrees(q)))
    return 0


def _cmd_urdf(args) -> int:
    from arm_model.urdf import robot_urdf
    print(robot_urdf(_robot(args.robot)))
    return 0


def _cmd_view(args) -> int:
    from arm_motion import view
    if args.live and args.run_dir:
        raise ValueError("view: give a RUN_DIR or --live, not both")
    from arm_bag import BagError
    mode = "live" if args.live else "replay" if args.run_dir else "model"
    try:
        return view.serve(mode, run_dir=args.run_dir, robot_file=args.robot, host=args.host,
                          port=args.port)
    except BagError as error:  # a run directory without a readable bag: the user's mistake
        raise ValueError(str(error)) from None


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="arm-motion", description=__doc__.splitlines()[0])
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="one scenario with one controller",
                         description="Run a scenario: planner, controller and simulator as three "
                                     "processes over DDS (or in process), with a bag, metrics, "
                                     "plots and a report.")
    _add_run_arguments(run)
    run.set_defaults(func=_cmd_run)

    cmp_ = sub.add_parser("compare", help="the paper's comparison: step and pick-and-place, "
                                          "CTC against PD+G, both splines")
    cmp_.add_argument("--out", default="runs/compare", metavar="DIR",
                      help="where the report and plots go (default runs/compare)")
    cmp_.add_argument("--transport", default="dds", choices=orchestrator.TRANSPORTS)
    cmp_.add_argument("--mode", default="lockstep",
                      choices=orchestrator.flag_parameter("mode").choices)
    cmp_.add_argument("--no-plots", action="store_true", help="skip plots")
    cmp_.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_interfaces_argument(cmp_)
    cmp_.set_defaults(func=_cmd_compare)

    swp = sub.add_parser("sweep", help="many in-process runs from a spec, on Dask; or: sweep "
                                       "report DIR",
                         description="arm-motion sweep SPEC.yaml --out DIR runs every run of the "
                                     "spec (see arm_sweep/__init__.py); arm-motion sweep report DIR "
                                     "plots a sweep's table.")
    swp.add_argument("target", nargs="+", metavar="SPEC.yaml | report DIR")
    swp.add_argument("--out", metavar="DIR", help="output directory (results.parquet, spec.yaml)")
    swp.add_argument("--scheduler", metavar="ADDRESS",
                     help="a running Dask scheduler, tcp://HOST:PORT (default: a LocalCluster "
                          "on 127.0.0.1)")
    swp.add_argument("--workers", type=int, metavar="N",
                     help="local worker processes (default: one per core; 0: serially, no Dask)")
    swp.add_argument("--resume", action="store_true", help="skip the runs already in DIR")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=_cmd_sweep)

    fk = sub.add_parser("fk", help="forward kinematics of joint angles (degrees)")
    fk.add_argument("q", nargs="+", type=float, metavar="Q", help="joint angles, deg")
    fk.add_argument("--rad", action="store_true", help="the angles are in radians")
    fk.add_argument("--robot", metavar="FILE")
    fk.set_defaults(func=_cmd_fk)

    ik = sub.add_parser("ik", help="inverse kinematics of a flange pose")
    ik.add_argument("x", type=float, help="flange position x, m, base frame")
    ik.add_argument("y", type=float, help="m")
    ik.add_argument("z", type=float, help="m")
    ik.add_argument("--zyz-deg", nargs=3, type=float, default=[0.0, 180.0, 0.0],
                    metavar=("A", "B", "C"), help="orientation, ZYZ Euler angles in degrees "
                                                  "(default 0 180 0: tool pointing down)")
    ik.add_argument("--seed-deg", nargs="+", type=float, metavar="Q",
                    help="joint angles (deg) the branch should be nearest (default zeros)")
    ik.add_argument("--robot", metavar="FILE")
    ik.set_defaults(func=_cmd_ik)

    view = sub.add_parser(
        "view", help="the arm in 3D in the browser: a recorded run, the live suite, or the model",
        description="Serve a 3D view of the arm (viser) and print its URL; Ctrl-C stops it. "
                    "RUN_DIR: replay a recorded run from its bag. --live: the running suite "
                    "over DDS (ROS_DOMAIN_ID). Neither: the model alone, joint sliders and a "
                    "draggable flange target solved by inverse kinematics.")
    view.add_argument("run_dir", nargs="?", metavar="RUN_DIR",
                      help="a run's output directory (or its bag/) to replay")
    view.add_argument("--live", action="store_true", help="show the running suite over DDS")
    view.add_argument("--robot", metavar="FILE",
                      help="robot description YAML (default: the run's plant, or "
                           "config/robot.yaml)")
    view.add_argument("--host", default="127.0.0.1",
                      help="address to serve on (default 127.0.0.1: this machine only)")
    view.add_argument("--port", type=int, default=8080, metavar="N", help="port (default 8080)")
    view.set_defaults(func=_cmd_view)

    urdf = sub.add_parser("urdf", help="print a URDF generated from the DH table")
    urdf.add_argument("--robot", metavar="FILE")
    urdf.set_defaults(func=_cmd_urdf)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    # Ctrl-C is KeyboardInterrupt even when the parent ignores SIGINT (a job started in the
    # background by a non-interactive shell inherits SIG_IGN, which Python then keeps)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _select_interfaces(args)
        return args.func(args)
    except orchestrator.RunError as exc:
        print(f"arm-motion: run failed: {exc}", file=sys.stderr)
        return 1
    except (ValueError, FileNotFoundError) as exc:  # DescriptionError, ScenarioError, IKError ...
        print(f"arm-motion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("arm-motion: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
