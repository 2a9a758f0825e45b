"""``zagi-sitl``: run the simulated Zagi, or trim and linearise its model.

Examples::

    zagi-sitl run                                  # lockstep SITL, airborne at trim, instance 0
    zagi-sitl run --turbulence light --wind 0,4,0 --faults faults.toml --instance 2
    zagi-sitl trim --airspeed 12 --gamma 3 --json
    zagi-sitl linearize --airspeed 10 --json
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from contract.cmdline import home_arg, parse_args, triple_arg
from contract.ports import HIL_PORT, WORLD_PORT, port
from contract.signing import key_file_arg


def _positive(text):
    v = float(text)
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def _instance(text):
    v = int(text)
    if not 0 <= v <= 99:
        raise argparse.ArgumentTypeError(f"instance must be 0..99, got {text!r}")
    return v


def _flight_condition(p):
    p.add_argument("--airspeed", type=_positive, default=None,
                   help="airspeed Va, m/s (default: the airframe's cruise_airspeed, 10 for book)")
    p.add_argument("--gamma", type=float, default=0.0, help="flight-path angle, deg, + climbing (default 0)")
    p.add_argument("--radius", type=float, default=math.inf,
                   help="turn radius, m, + right, - left (default: straight)")
    p.add_argument("--airframe", default="book", help="airframe name or .toml path (default book)")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")


def build_parser() -> argparse.ArgumentParser:
    from zagi_airframe.airframe import list_airframes
    from .sensors import list_presets
    from .wind import TURBULENCE
    ap = argparse.ArgumentParser(prog="zagi-sitl", description=__doc__.splitlines()[0],
                                 epilog=__doc__.split("Examples::", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, metavar="{run,trim,linearize}")
    run = sub.add_parser("run", help="run the simulator on the HIL and world links",
                         description="Simulate the Zagi and talk MAVLink: HIL_SENSOR/HIL_GPS and the "
                                     "air-data and attitude-unit messages to the autopilot "
                                     f"(127.0.0.1:{HIL_PORT}+10N), HIL_ACTUATOR_CONTROLS back, in "
                                     "lockstep; fault commands and ground truth on the world "
                                     f"endpoint (127.0.0.1:{WORLD_PORT}+10N).")
    run.add_argument("--seed", type=int, default=0, help="seed of every random source (default 0)")
    run.add_argument("--airframe", default="book",
                     help=f"airframe: {', '.join(list_airframes())} or a .toml path (default book)")
    run.add_argument("--sensors", default="default", metavar="PRESET",
                     help=f"sensor preset: {', '.join(list_presets())} or a .toml path (default default)")
    run.add_argument("--wind", type=triple_arg("--wind N,E,D"), default=(0.0, 0.0, 0.0), metavar="N,E,D",
                     help="steady wind towards north, east, down, m/s (default 0,0,0)")
    run.add_argument("--turbulence", choices=list(TURBULENCE), default="none",
                     help="Dryden turbulence (default none)")
    run.add_argument("--faults", metavar="FILE", help="TOML file of [[fault]] entries (docs/faults.md)")
    run.add_argument("--start", choices=("air", "ground"), default="air",
                     help="air: at trim, frozen until armed; ground: hand launch when armed "
                          "with throttle > 0.5 (default air)")
    run.add_argument("--hold", action="store_true",
                     help="start held at t = 0 until a world-endpoint client sends "
                          "MAV_CMD_ZAGI_SIM_RUN_UNTIL (scripted, repeatable runs)")
    run.add_argument("--home", type=home_arg, default=None, metavar="LAT,LON,ALT",
                     help="home position, deg, deg, m MSL (default 47.397742,8.545594,488)")
    run.add_argument("--airspeed", type=_positive, default=None,
                     help="start/launch airspeed, m/s (default: the airframe's cruise_airspeed, 10 for book)")
    run.add_argument("--altitude", type=float, default=100.0, help="airborne start height above home, m (default 100)")
    run.add_argument("--heading", type=float, default=0.0, help="start heading, deg (default 0, north)")
    run.add_argument("--rate", type=float, default=100.0, help="HIL_SENSOR rate, 50..250 Hz (default 100)")
    run.add_argument("--physics-rate", type=float, default=200.0, help="RK4 rate, >= 200 Hz (default 200)")
    run.add_argument("--truth-rate", type=float, default=25.0,
                     help="ground-truth rate on the world endpoint and in --truth, Hz of sim time (default 25)")
    run.add_argument("--truth", metavar="FILE", help="write the ground truth to this CSV (truth.csv of a run folder)")
    run.add_argument("--realtime", action="store_true", help="pace to the wall clock instead of lockstep")
    run.add_argument("--speedup", type=_positive, default=1.0, help="with --realtime: N times the wall clock")
    run.add_argument("--instance", type=_instance, default=0, help="instance N: its ports and system id 1+N (contract/ports.py), default 0")
    run.add_argument("--duration", type=_positive, default=None, help="stop after this many simulated seconds")
    run.add_argument("--signing-key", type=key_file_arg, metavar="FILE",
                     help="MAVLink 2 signing key file (64 hex digits or a passphrase): HIL frames and world "
                          "traffic are signed; unsigned actuator commands and fault commands are refused")
    run.add_argument("--json", action="store_true", help="print the exit summary as JSON")
    for name, helptext in (("trim", "trim the nonlinear model and print the state and inputs"),
                           ("linearize", "linearise about a trim: A/B matrices and the modes")):
        p = sub.add_parser(name, help=helptext, description=helptext.capitalize() + ".")
        _flight_condition(p)
    return ap


def _fmt_matrix(name, m, rows, cols):
    lines = [f"{name}", "          " + "".join(f"{c:>11}" for c in cols)]
    for r, row in zip(rows, m):
        lines.append(f"  {r:>8}" + "".join(f"{v:11.4f}" for v in row))
    return "\n".join(lines)


def _radius(r):
    return "straight" if r is None else f"{r:.1f} m"


def _print_trim(tr):
    d = tr.to_dict()
    deg = math.degrees
    print(f"trim of {d['airframe']}: Va {d['Va']:.3f} m/s, gamma {deg(d['gamma']):.2f} deg, "
          f"radius {_radius(d['radius'])}")
    print(f"  alpha {deg(tr.alpha):8.3f} deg   beta {deg(tr.beta):8.3f} deg")
    print(f"  phi   {deg(tr.phi):8.3f} deg   theta {deg(tr.theta):8.3f} deg")
    print(f"  u {tr.u:.4f}  v {tr.v:.4f}  w {tr.w:.4f} m/s;  p {tr.p:.4f}  q {tr.q:.4f}  r {tr.r:.4f} rad/s")
    print(f"  elevator {tr.elevator:.4f} rad ({deg(tr.elevator):.2f} deg)  throttle {tr.throttle:.4f}  "
          f"aileron {tr.aileron:.4f} rad  rudder {tr.rudder:.4f} rad")
    print(f"  residual max|xdot| {tr.residual:.2e}")


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def cmd_trim(args) -> int:
    from zagi_airframe import load_airframe, trim
    af = load_airframe(args.airframe)
    tr = trim(args.airspeed or af.cruise_airspeed, math.radians(args.gamma), args.radius, af)
    if args.json:
        print(json.dumps(_jsonable({"trim": tr.to_dict()}), indent=2))
    else:
        _print_trim(tr)
    return 0


def cmd_linearize(args) -> int:
    from contract.states import LAT_INPUTS, LAT_STATES, LON_INPUTS, LON_STATES
    from zagi_airframe import linearize, load_airframe
    af = load_airframe(args.airframe)
    lin = linearize(args.airspeed or af.cruise_airspeed, math.radians(args.gamma), args.radius, af)
    if args.json:
        print(json.dumps(_jsonable(lin.to_dict()), indent=2))
        return 0
    _print_trim(lin.trim)
    print()
    print(_fmt_matrix("A_lon", lin.A_lon, LON_STATES, LON_STATES))
    print(_fmt_matrix("B_lon", lin.B_lon, LON_STATES, LON_INPUTS))
    print(_fmt_matrix("A_lat", lin.A_lat, LAT_STATES, LAT_STATES))
    print(_fmt_matrix("B_lat", lin.B_lat, LAT_STATES, LAT_INPUTS))
    print("\nmodes (Tables 8.1/8.2 layout)")
    print(f"  {'mode':<13}{'roots':<34}{'wn rad/s':>10}{'zeta':>8}{'tau s':>9}")
    for m in lin.modes:
        roots = ", ".join(f"{re:.3f}{im:+.3f}j" if im else f"{re:.3f}" for re, im in m["roots"])
        zeta = "" if math.isnan(m["zeta"]) else f"{m['zeta']:.3f}"
        print(f"  {m['name']:<13}{roots:<34}{m['wn']:10.3f}{zeta:>8}{m['time_constant']:9.2f}")
    return 0


def cmd_run(args) -> int:
    from .faults import load_fault_file
    from .server import serve
    from contract.geodesy import DEFAULT_HOME

    from .world import World
    faults = load_fault_file(args.faults) if args.faults else None
    world = World(airframe=args.airframe, sensors=args.sensors, seed=args.seed, wind_ned=args.wind,
                  turbulence=args.turbulence, start=args.start, home=args.home or DEFAULT_HOME,
                  airspeed=args.airspeed, altitude=args.altitude, heading=math.radians(args.heading),
                  sensor_rate=args.rate, physics_rate=args.physics_rate, faults=faults)
    log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if args.json else print
    mode = f"realtime x{args.speedup:g}" if args.realtime else "lockstep"
    log(f"zagi-sitl: airframe {world.af.name}, sensors {world.sensor_cfg['name']}, seed {args.seed}, "
        f"{mode}, {1e6 / world.period_usec:g} Hz sensors, {args.start} start")
    log(f"zagi-sitl: HIL -> 127.0.0.1:{port(HIL_PORT, args.instance)} (autopilot), "
        f"world endpoint 127.0.0.1:{port(WORLD_PORT, args.instance)}; Ctrl-C stops")
    for f in world.faults.faults:
        log(f"zagi-sitl: scheduled fault: {f.describe()}")
    key = args.signing_key.key if args.signing_key is not None else None
    try:
        summary = serve(world, args.instance, args.realtime, args.speedup, args.duration,
                        args.truth_rate, log=log, hold=args.hold, signing_key=key, truth_path=args.truth)
    except OSError as exc:
        print(f"zagi-sitl: cannot open the links: {exc} (is another instance running? try --instance N)",
              file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(_jsonable(summary), indent=2))
    else:
        link = summary["link"]
        log(f"zagi-sitl: {summary['sim_time']:.2f} s simulated in {summary['wall_time']:.2f} s "
            f"({summary['realtime_factor']:.1f}x); replies {link['replies']}, stale {link['stale']}, "
            f"bad datagrams {link['bad']}, foreign {link['foreign']}, rejected commands {link['rejected']}; "
            f"waits spun {summary['wait']['spins']}, slept {summary['wait']['sleeps']} "
            f"(CPU share of the spins {summary['wait']['cpu_share']:.2f}), waited {summary['wait']['waited_s']:.2f} s")
    return 0


def main(argv=None) -> int:
    from .faults import FaultError
    from zagi_airframe.trim import TrimError
    args = parse_args(build_parser(), argv)
    handlers = {"run": cmd_run, "trim": cmd_trim, "linearize": cmd_linearize}
    try:
        return handlers[args.command](args)
    except (TrimError, FaultError, ValueError) as exc:
        print(f"zagi-sitl {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
