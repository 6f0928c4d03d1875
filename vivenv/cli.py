"""Command line: ``vivenv {modes, simulate, compare, cylinder, stability, damper}``.

``vivenv damper replay|fit``: the MR damper against a measured record (``vivenv.cli_damper``).

Human-readable output by default, ``--json`` for machines. ``--set NAME=VALUE``
(repeatable) overrides any ``SystemParams`` field (or ``CylinderParams``
field for ``cylinder``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from .physics.integrate import DEFAULT_DT, SimulationDiverged, Simulator, dominant_frequency
from .physics.params import SystemParams
from .validation import parse_speeds


def _coerce(cls: type, name: str, text: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        raise ValueError(f"unknown parameter {name!r}; choose from {sorted(fields)}")
    default = fields[name].default
    if default is None:  # optional numbers (gamma): a number, or "none" for the default
        if text.lower() == "none":
            return None
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"--set {name}={text!r}: not a number or 'none'") from None
    try:
        if isinstance(default, bool):
            return text.lower() in ("1", "true", "yes")
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
    except ValueError:
        raise ValueError(f"--set {name}={text!r}: not a {type(default).__name__}") from None
    return text


def parse_sets(cls: type, items: Sequence[str] | None) -> dict[str, Any]:
    """``["k=10", "wake=uniform"]`` -> typed field overrides of dataclass ``cls``."""
    out: dict[str, Any] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects NAME=VALUE, got {item!r}")
        out[name.strip()] = _coerce(cls, name.strip(), value.strip())
    return out


def _emit(result: dict[str, Any], as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(result))
    else:
        print("\n".join(lines))


def run_simulation(params: SystemParams, u: float, duration: float, dt: float) -> dict[str, float]:
    """Simulate from the default initial state; measures over the second half."""
    traj = Simulator(params, dt).simulate(duration, u).steady(0.5)
    eta = traj.midspan
    return {
        "amplitude": float(np.max(np.abs(eta))),
        "rms": float(np.sqrt(np.mean(eta**2))),
        "frequency": dominant_frequency(traj.t, eta),
        "stroke": float(np.max(np.abs(traj.stroke))),
        "wake_amplitude": float(np.max(np.abs(traj.wake))),
    }


def cmd_modes(args: argparse.Namespace) -> None:
    from .physics.linear import exact_frequencies, natural_frequencies

    p = SystemParams(**parse_sets(SystemParams, args.set))
    if args.exact:
        beta = p.beta if p.absorber == "tmd" else 0.0
        omega = exact_frequencies(p.k, beta, p.xi_tmd, args.count, m_a=p.m_a)
    else:
        omega = natural_frequencies(p, args.count)
    kind = "exact" if args.exact else f"Galerkin, n_modes={p.n_modes}"
    lines = [f"natural frequencies ({kind}):"]
    lines += [f"  {i + 1:2d}  {w:12.6f}" for i, w in enumerate(omega)]
    _emit({"omega": [float(w) for w in omega]}, args.json, lines)


def cmd_simulate(args: argparse.Namespace) -> None:
    sets = parse_sets(SystemParams, args.set)
    if args.absorber:
        sets["absorber"] = args.absorber
    p = SystemParams(**sets)
    res = run_simulation(p, args.u, args.duration, args.dt)
    res.update(u=args.u, absorber=p.absorber, duration=args.duration)
    _emit(res, args.json, [f"{k:>15s}: {v}" for k, v in res.items()])


def _simulation_job(job: tuple[SystemParams, float, float, float]) -> dict[str, float]:
    return run_simulation(*job)


def cmd_compare(args: argparse.Namespace) -> None:
    from .sweep import parallel_map

    p = SystemParams(**parse_sets(SystemParams, args.set))
    speeds = np.array(parse_speeds(args.speeds))
    jobs = [(p.replace(absorber=a), float(u), args.duration, args.dt)
            for u in speeds for a in ("none", "tmd")]  # fmt: skip
    # In this process by default; --backend ray spreads the runs over a Ray cluster.
    sims = parallel_map(_simulation_job, jobs, None if args.backend == "ray" else 1,
                        args.backend, args.address)  # fmt: skip
    rows = []
    for u, bare, tmd in zip(speeds, sims[::2], sims[1::2], strict=True):
        # no flow (u = 0) from the default start: nothing moves, no ratio
        arr = (100.0 * (bare["amplitude"] - tmd["amplitude"]) / bare["amplitude"]
               if bare["amplitude"] > 0 else None)  # fmt: skip
        rows.append({"u": float(u), "none": bare, "tmd": tmd, "arr_percent": arr})
    peak_bare = max(r["none"]["amplitude"] for r in rows)
    peak_tmd = max(r["tmd"]["amplitude"] for r in rows)
    peak_arr = 100.0 * (peak_bare - peak_tmd) / peak_bare if peak_bare > 0 else None
    res = {"rows": rows, "peak_none": peak_bare, "peak_tmd": peak_tmd, "peak_arr_percent": peak_arr}
    lines = [
        f"max |eta(1/2)| over the steady half of {args.duration:g} time units;"
        f" TMD c={p.c}, k={p.k}, beta={p.beta} at xi={p.xi_tmd}",
        f"{'u':>6s} {'no absorber':>12s} {'TMD':>10s} {'ARR %':>8s}",
    ]
    lines += [f"{r['u']:6.3f} {r['none']['amplitude']:12.5f} {r['tmd']['amplitude']:10.5f} "
              + (f"{r['arr_percent']:8.1f}" if r["arr_percent"] is not None else f"{'-':>8s}")
              for r in rows]  # fmt: skip
    if peak_arr is not None:
        lines.append(f"peak over the grid: {peak_bare:.5f} -> {peak_tmd:.5f} "
                     f"(reduction of the peak {peak_arr:.1f} %)")  # fmt: skip
    _emit(res, args.json, lines)


def cmd_cylinder(args: argparse.Namespace) -> None:
    from .physics.cylinder import CylinderParams, harmonic_balance_lock_in, simulate_cylinder

    p = CylinderParams(**parse_sets(CylinderParams, args.set))
    r = simulate_cylinder(p, args.ur, args.duration)
    res = {k: r[k] for k in ("amplitude", "wake_amplitude", "frequency")}
    res["harmonic_balance_amplitude_at_lock_in"] = harmonic_balance_lock_in(p)[0]
    res.update(ur=args.ur, **dataclasses.asdict(p))
    _emit(res, args.json, [f"{k:>38s}: {v}" for k, v in res.items()])


def cmd_stability(args: argparse.Namespace) -> None:
    from .physics.linear import linear_stability

    p = SystemParams(**parse_sets(SystemParams, args.set))
    speeds = np.array(parse_speeds(args.speeds))
    res: dict[str, Any] = {"speeds": speeds.tolist()}
    lines = []
    # de Langre (2006): lock-in is coupled-mode flutter of the conservative
    # linearisation; "damped" keeps every term (the van der Pol wake is then
    # unstable about rest at every u, so its growth rate is the figure to read).
    for label, full in (("coupled_mode_flutter", False), ("damped", True)):
        st = linear_stability(p, speeds, wake_damping=full, dissipation=full)
        res[label] = {"growth": [float(g) for g in st.growth],
                      "frequency": [float(f) for f in st.frequency],
                      "bands": [list(map(float, b)) for b in st.bands]}  # fmt: skip
        bands = [tuple(round(x, 4) for x in b) for b in st.bands]
        lines.append(f"{label}: unstable band(s) {bands}; max growth {np.max(st.growth):.4f}")
    lines.insert(0, f"linear stability of {p.absorber!r} system, u in [{speeds[0]}, {speeds[-1]}]")
    _emit(res, args.json, lines)


def cmd_damper(args: argparse.Namespace) -> None:
    """The sinusoidal test of one device: ``x = stroke sin(frequency t)``, constant command.

    SI by default (m, rad/s, V, N, J); ``--dimensionless``: the beam's units
    (span, the beam's time unit, force ``E I / l**2``) with the MR damper
    scaled by ``mr_scaling.dimensionless_mr`` (``docs/model.md`` section 9).
    """
    from . import validation as V
    from .physics import mr_damper as mr
    from .physics.mr_scaling import dimensionless_mr

    if args.stroke is None or args.frequency is None:
        raise ValueError("the sinusoidal test needs --stroke and --frequency "
                         "(or: vivenv damper replay|fit FILE)")  # fmt: skip
    stroke = V.positive("stroke", args.stroke)
    omega = V.positive("frequency", args.frequency)
    cycles = V.integer("cycles", args.cycles, 1, 1000)
    samples = V.integer("samples", args.samples, 8, 100_000)
    units = "beam" if args.dimensionless else "SI"
    if args.device == "mr":
        params = dimensionless_mr().params if args.dimensionless else mr.SPENCER_1997
        command = V.in_range("command", args.voltage, 0.0, params.v_max)
        loop = mr.simulate_sinusoid(params, stroke, omega, command, cycles=cycles,
                                    samples=samples)  # fmt: skip
    else:
        if args.damping is None:
            raise ValueError("--device viscous needs --damping C")
        c = V.nonnegative("damping", args.damping)
        command = 0.0
        t = np.linspace(0.0, 2.0 * np.pi / omega, samples + 1)
        xd = stroke * omega * np.cos(omega * t)
        zeros = np.zeros_like(t)
        loop = mr.Loop(t, stroke * np.sin(omega * t), xd, c * xd, zeros, zeros, zeros,
                       stroke, omega, command)  # fmt: skip
    res: dict[str, Any] = {
        "device": args.device, "units": units, "stroke": stroke, "frequency": omega,
        "command": command, "peak_force": loop.peak_force, "force_max": loop.force_max,
        "force_min": loop.force_min, "energy_per_cycle": loop.energy,
        "equivalent_damping": loop.equivalent_damping,
    }  # fmt: skip
    lines = [f"{args.device} damper, {units} units: x = {stroke:g} sin({omega:g} t),"
             f" command {command:g} V"]  # fmt: skip
    lines += [
        f"{k.replace('_', ' '):>20s}: {res[k]:.6g}"
        for k in ("peak_force", "force_max", "force_min", "energy_per_cycle", "equivalent_damping")
    ]
    if args.json:
        res.update(time=loop.t.tolist(), displacement=loop.x.tolist(),
                   velocity=loop.velocity.tolist(), force=loop.force.tolist())  # fmt: skip
    _emit(res, args.json, lines)


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``prog: error: ...``, exit 2), without the usage dump."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="vivenv", description=__doc__.splitlines()[0])
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter")
        sp.add_argument("--json", action="store_true", help="machine-readable output")
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks of errors")  # fmt: skip

    sp = sub.add_parser("modes", help="natural frequencies of beam + absorber")
    sp.add_argument("--exact", action="store_true", help="exact characteristic equation")
    sp.add_argument("--count", type=int, default=5)
    common(sp)
    sp.set_defaults(func=cmd_modes)

    for name, func, helptext in (
        ("simulate", cmd_simulate, "simulate one flow speed"),
        ("compare", cmd_compare, "with and without the absorber: amplitude reduction"),
    ):
        sp = sub.add_parser(name, help=helptext)
        sp.add_argument("--duration", type=float, default=200.0)
        sp.add_argument("--dt", type=float, default=DEFAULT_DT)
        if name == "simulate":
            sp.add_argument("--u", type=float, default=1.0, help="flow speed (dimensionless)")
            sp.add_argument("--absorber", choices=("none", "tmd"))
        else:
            sp.add_argument("--speeds", default="0.6:1.5:10", help="START:STOP:COUNT or a list")
            sp.add_argument("--backend", choices=("process", "ray"), default="process")
            sp.add_argument("--address", help="Ray cluster for --backend ray (auto, HOST:PORT)")
        common(sp)
        sp.set_defaults(func=func)

    sp = sub.add_parser("cylinder", help="Facchinetti rigid-cylinder validation")
    sp.add_argument("--ur", type=float, required=True, help="reduced velocity U / (f D)")
    sp.add_argument("--duration", type=float, default=3000.0)
    common(sp)
    sp.set_defaults(func=cmd_cylinder)

    sp = sub.add_parser("stability", help="linear stability about rest and lock-in bands")
    sp.add_argument("--speeds", default="0.2:2.0:181", help="START:STOP:COUNT or a comma list")
    common(sp)
    sp.set_defaults(func=cmd_stability)

    sp = sub.add_parser("damper", help="sinusoidal test of a damper: peak force, energy per cycle")
    sp.add_argument("--device", choices=("mr", "viscous"), default="mr")
    sp.add_argument(
        "--stroke",
        type=float,
        help="amplitude of x = stroke sin(frequency t): m, or span (--dimensionless)",
    )
    sp.add_argument(
        "--frequency",
        type=float,
        help="angular frequency: rad/s, or dimensionless (--dimensionless)",
    )
    # dest: "command" is the subcommand's name in main()
    sp.add_argument(
        "--command", dest="voltage", type=float, default=0.0, help="constant command, V (mr)"
    )
    sp.add_argument("--damping", type=float, help="viscous coefficient (viscous)")
    sp.add_argument("--dimensionless", action="store_true", help="the beam's units")
    sp.add_argument("--cycles", type=int, default=3, help="periods run; the last is reported")
    sp.add_argument("--samples", type=int, default=400, help="samples of the reported period")
    sp.add_argument("--json", action="store_true", help="machine-readable output, with arrays")
    sp.set_defaults(func=cmd_damper)
    from .cli_damper import add_subcommands

    add_subcommands(sp, _Parser)  # replay, fit: a measured record
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Exit 0 on success, 2 on a usage error (bad value), 1 on a failure, 130 on Ctrl-C.

    Each error is one line on stderr; ``--debug`` adds the traceback.
    """
    args = build_parser().parse_args(argv)
    prog = f"vivenv {args.command}"
    try:
        args.func(args)
    except (ValueError, TypeError) as exc:
        return _fail(args, 2, f"{prog}: error: {exc}")
    except SimulationDiverged as exc:
        return _fail(args, 1, f"{prog}: simulation diverged: {exc}")
    except MemoryError:
        return _fail(args, 1, f"{prog}: out of memory; use a shorter run or fewer modes")
    except KeyboardInterrupt:
        return _fail(args, 130, f"{prog}: interrupted")
    return 0


def _fail(args: argparse.Namespace, code: int, line: str) -> int:
    if args.debug:
        import traceback

        traceback.print_exc()
    print(line, file=sys.stderr)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
