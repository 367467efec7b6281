"""``olap pareto``, ``olap sweep``, ``olap gradients`` and ``olap stint``: the analyses of a
problem, printed and written."""
from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np

from .. import progress
from ..errors import OlapError, OlapWarning, SolverError
from ..lap import format_time
from ..problem import BUDGET_KEYS, Problem, default_problem_path, parse_budget
from ..util import fileio
from ..util.fileio import write_text_atomic
from .common import LINE_ARG, command, load_problem, warn_unused_tuning
from .tables import sweep_table


def add_pareto(sub):
    """The parser of ``olap pareto``: lap time against the energy budget."""
    pa = command(sub, "pareto", "lap time against energy budget (OCP), with the marginal "
                  "value of energy and a capped-power QSS baseline", cmd_pareto)
    pa.add_argument("--points", type=int, default=5, help="number of budgets (default 5)")
    pa.add_argument("--lowest", type=float, default=80.0,
                    help="lowest budget, %% of the unconstrained lap's energy (default 80)")
    pa.add_argument("--budget", action="append", default=[], metavar="KWH|LITRES",
                    help="a budget per lap to solve as one more point of the front: kWh (17.5, "
                    "17.5kWh) or litres of fuel (1.9L) (repeat)")
    pa.add_argument("--line", **LINE_ARG)
    pa.add_argument("--out", default="olap_pareto", help="output folder (default: olap_pareto)")


def add_sweep(sub):
    """The parser of ``olap sweep``: a parameter sweep on a process pool or a dask cluster."""
    sw = command(sub, "sweep", "parameter sweep (grid or one-at-a-time) on a process pool or "
                  "a dask cluster; writes sweep.csv", cmd_sweep)
    sw.add_argument("--param", action="append", required=True, metavar="NAME=LO:HI:N",
                    help="e.g. vehicle.aero.cda=0.6:1.2:7 or tyre.pdy1=1.5,1.6,1.7 (repeat); a "
                    "powertrain state's figure in its file's unit, e.g. "
                    "powertrain.battery.cells_series=150,176")
    sw.add_argument("--method", choices=("qss", "ocp"), default=None,
                    help="solver (default: [solver] method, else qss; a free line selects the "
                    "ocp)")
    sw.add_argument("--design", choices=("grid", "oat"), default="grid")
    sw.add_argument("--line", **LINE_ARG)
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="dask.distributed scheduler address (needs the [dask] extra)")
    sw.add_argument("--connect-timeout", type=float, default=5.0, metavar="SECONDS",
                    help="give up on a scheduler that does not answer within this (default 5)")
    sw.add_argument("--out", default=None, metavar="FILE", help="output CSV, or Parquet "
                    "by its suffix .parquet (needs the [parquet] extra), written as the rows "
                    "finish (default sweep.csv)")
    sw.add_argument("--resume", default=None, metavar="FILE",
                    help="continue the sweep in FILE (an interrupted run's output; the same "
                    "--param, --design, problem, --method and --line): its variants are not "
                    "run again, except those lost with their workers")
    sw.add_argument("--chunk-size", type=int, default=None, metavar="N",
                    help="variants per task (default: about 4 tasks per worker, at most 16 "
                    "QSS or 8 OCP variants; the OCP variants of a task share one NLP)")
    sw.epilog = ("The output is rewritten atomically as rows finish: it is always a whole CSV "
                 "(or Parquet file), in design order (column 'variant'). A worker that dies costs only the "
                 "variants it was running: they are run once more, then become rows with "
                 "status 'lost' and the reason. Ctrl-C stops at once (exit 130): the rows "
                 "finished so far stay in the output and --resume continues it. Failed "
                 "variants are listed on stderr, one line each; the exit code is 0 when any "
                 "variant succeeded, 2 when none did (or on an input error).")


def add_gradients(sub):
    """The parser of ``olap gradients``: dT/dp and dE/dp of the optimal lap."""
    gr = command(sub, "gradients", "dT/dp and dE/dp of the optimal lap, from one solve (NLP "
                  "parametric sensitivity)", cmd_gradients)
    gr.add_argument("--param", action="append", default=None, metavar="NAME",
                    help="parameter (repeat), dotted (aero.cda) or its last part when that is "
                    "unique (cda); 'power' is the power or torque factor; default: mass, cda, "
                    "cla, frr, pdx1/2, pdy1/2, power (a two-track car: its chassis and tyre "
                    "figures); a powertrain state's figure by its dotted name, e.g. "
                    "powertrain.thermal.machine.t_max_c")
    gr.add_argument("--line", **LINE_ARG)
    gr.add_argument("--plot", default=None, metavar="PNG", help="write a tornado plot")


def add_stint(sub):
    """The parser of ``olap stint``: a stint's or a race's per-lap energy plan."""
    st = command(sub, "stint", "plan a stint or a race: per-lap energy budgets from one "
                  "allowance (OCP), or a car's powertrain states (SOC, temperatures) carried "
                  "from lap to lap; writes stint.csv, stint.png and each lap's CSV", cmd_stint)
    st.add_argument("--laps", type=int, default=None, help="laps of the stint (default: "
                    "[stint] laps)")
    allowance = st.add_mutually_exclusive_group()
    allowance.add_argument("--energy", type=float, default=None, metavar="KWH",
                           help="the allowance: store energy for the whole stint [kWh] "
                           "(battery; fuel energy on an ICE car)")
    allowance.add_argument("--fuel", type=float, default=None, metavar="LITRES",
                           help="the allowance as fuel for the whole stint [L] (ICE)")
    st.add_argument("--fuel-density", type=float, default=None, metavar="KG_PER_L",
                    help="fuel density for the mass burnt off (ICE; default 0.745, petrol; 0: "
                    "no burn-off)")
    st.add_argument("--grip-decay", default=None, metavar="RATE",
                    help="grip lost per lap on the tyres' lambda_mu, e.g. 0.2%%/lap or 0.002")
    st.add_argument("--fixed-time", action="append", default=[], metavar="LAPS=SECONDS",
                    help="laps at a fixed lap time (safety car: the least energy for it), e.g. "
                    "8-10=140 (laps from 1; repeat)")
    st.add_argument("--speed-cap", action="append", default=[], metavar="LAPS=KMH[@FROM-TO]",
                    help="laps under a speed cap, over FROM-TO metres of the lap (pit lane), "
                    "e.g. 1,20=60@0-350 (repeat)")
    st.add_argument("--start", action="append", default=[], metavar="STATE=VALUE,...",
                    help="a car with powertrain states: the stint's start states over the "
                    "car's own, e.g. soc=0.9,T_machine=60 (SOC a fraction, temperatures in "
                    "degC; over [stint.start]; repeat)")
    st.add_argument("--line", **LINE_ARG)
    st.add_argument("--no-compare", action="store_true",
                    help="skip the 'equal energy per lap' and 'flat out until empty' baselines")
    st.add_argument("--out", default="olap_stint", help="output folder (default: olap_stint)")


def cmd_pareto(args) -> int:
    from ..planning import capped_power_lap, pareto
    from ..plots import write_pareto

    if args.points < 2:
        raise OlapError(f"--points {args.points}: need at least 2")
    if not 0 < args.lowest < 100:
        raise OlapError(f"--lowest {args.lowest}: must be a percentage in (0, 100)")
    out = Path(args.out)
    fileio.check_writable(out)
    problem = load_problem(args)
    line = args.line or problem.solver.get("line", "fixed")
    fractions = np.linspace(1.0, args.lowest / 100.0, args.points)
    tr, car = problem.track, problem.vehicle
    opts = problem.ocp_options()
    file_budget = opts.pop("energy_budget", None)
    from ..lap import describe

    print(f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m; {car.name}: "
          f"{describe(car.model, 'ocp', line)}")
    if file_budget is not None:  # the problem's own budget is one point of the front
        print(f"  with the problem's budget, {file_budget / 3.6e6:.3f} kWh")
    asked = tuple(parse_budget(b, car, "--budget") for b in args.budget)
    for b in asked:
        print(f"  with the budget {b / 3.6e6:.3f} kWh (--budget)")
    include = (() if file_budget is None else (file_budget,)) + asked

    def point(pt):  # the bar (a terminal's) counts the budgets and shows the last one solved;
        # the workers finish in any order: the front's table below gives them in order
        bar.update()
        bar.status(f"budget {pt.budget / 3.6e6:.3f} kWh: {pt.time:.3f} s ({pt.lap.status})")

    with progress.bar(len(fractions) + len(include), "pareto", unit="budget") as bar, \
            progress.ipopt_lines("OCP"):
        front = pareto(tr, car, fractions=fractions, line=line, include=include,
                       regularisation=opts.get("regularisation", 1e-3),
                       ipopt=problem.ipopt_options(), retry=opts.get("retry", True),
                       progress=point)
    heuristics = []
    for pt in front.points:  # the QSS baseline: a failure here never costs the front
        try:
            heuristics.append(capped_power_lap(tr, car, pt.budget))
        except OlapError as exc:
            warnings.warn(f"capped-power QSS baseline at {pt.budget / 3.6e6:.3f} kWh: {exc}",
                          OlapWarning)
            heuristics.append(None)
    print(front.table())
    rows = ["budget_pct,budget_kWh,energy_kWh,lap_time_s,delta_s,s_per_kWh,status,"
            "heuristic_lap_time_s,heuristic_power_pct,heuristic_status,label"]
    print(f"\n{'budget %':>9}{'optimal s':>11}{'capped-power QSS s':>20}{'gain s':>9}")
    laps = {}
    for k, (pt, h) in enumerate(zip(front.points, heuristics)):
        spk = pt.seconds_per_kwh
        pct = 100 * pt.budget / front.energy_unconstrained
        ht = h.time if h is not None and h.success else float("nan")
        hf = 100 * h.info.get("power_factor", float("nan")) if h is not None and h.success \
            else float("nan")
        rows.append(f"{pct:.2f},{pt.budget / 3.6e6:.6f},{pt.store / 3.6e6:.6f},{pt.time:.4f},"
                    f"{pt.time - front.unconstrained.time:.4f},"
                    f"{'' if spk is None else f'{spk:.4f}'},{pt.lap.status},"
                    f"{'' if not math.isfinite(ht) else f'{ht:.4f}'},"
                    f"{'' if not math.isfinite(hf) else f'{hf:.2f}'},"
                    f"{'error' if h is None else h.status},\"{pt.lap.label}\"")
        hs = f"{ht:>20.3f}{ht - pt.time:>9.3f}" if math.isfinite(ht) else \
            f"{('(' + (h.status if h is not None else 'error') + ')'):>20}{'':>9}"
        print(f"{pct:>9.1f}{pt.time:>11.3f}{hs}")
        if pt.lap.success:
            laps[f"lap_{k:02d}_{pct:.0f}pct.csv"] = pt.lap
    for name, lap in laps.items():
        lap.to_csv(out / name)
    write_text_atomic(out / "pareto.csv", "\n".join(rows) + "\n")
    write_pareto(front, out / "pareto.png")
    print(f"wrote {out}/")
    failed = [pt for pt in front.points if not pt.lap.success]
    if failed:
        raise SolverError(f"{len(failed)} budget(s) did not converge: {failed[0].lap.message}")
    return 0


def _parse_param(text):
    name, eq, spec = text.partition("=")
    if not eq or not name.strip():
        raise OlapError(f"--param {text!r}: expected NAME=LO:HI:N or NAME=v1,v2,...")
    try:
        if ":" in spec:
            lo, hi, n = spec.split(":")
            n = int(n)
            if n < 1:
                raise OlapError(f"--param {text!r}: N = {n}: must be at least 1 (LO:HI:N)")
            values = np.linspace(float(lo), float(hi), n)
        else:
            values = np.array([float(v) for v in spec.split(",")])
    except ValueError:
        raise OlapError(f"--param {text!r}: values must be numbers (LO:HI:N or v1,v2,...)") \
            from None
    if len(values) == 0:
        raise OlapError(f"--param {text!r}: no values")
    if not np.all(np.isfinite(values)):
        raise OlapError(f"--param {text!r}: values must be finite numbers")
    return name.strip(), values


def cmd_sweep(args) -> int:
    from ..sweeps import LOST, VARIES, design

    out = args.resume or args.out or "sweep.csv"
    if args.resume and args.out and Path(args.out).resolve() != Path(args.resume).resolve():
        raise OlapError(f"--resume {args.resume} with --out {args.out}: a resumed sweep goes on "
                        f"in its own file; give --resume alone")
    if not args.connect_timeout > 0:
        raise OlapError(f"--connect-timeout {args.connect_timeout:g}: must be > 0 (seconds)")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise OlapError(f"--chunk-size {args.chunk_size}: must be at least 1")
    fileio.check_file_writable(out)  # before the problem's mesh check and any variant
    problem = load_problem(args)
    from ..problem import resolve_method

    args.method, args.line, note = resolve_method(problem, args.method, args.line,
                                                  allowed=("qss", "ocp"))
    warn_unused_tuning(problem, args.method)
    file_budget = problem.ocp_options().get("energy_budget")
    if args.method == "ocp" and file_budget is not None:
        print(f"each variant within the problem's energy budget, "
              f"{file_budget / 3.6e6:g} kWh per lap")
    if note:
        print(f"method: {note}")
    params = dict(_parse_param(p) for p in args.param)
    from ..ocp.parameters import check_parameter_names
    from ..sweeps import base_values

    check_parameter_names(problem.vehicle, params)  # before connecting to a cluster
    base = base_values(problem.vehicle, params)
    n_variants = len(design(params, args.design, base))
    client = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise OlapError("--scheduler needs dask.distributed: pip install 'olap[dask]'") \
                from None
        try:
            client = Client(args.scheduler, timeout=args.connect_timeout)
        except (OSError, TimeoutError, ValueError) as exc:  # unreachable, or a bad address
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise OlapError(f"--scheduler {args.scheduler}: cannot connect ({reason})") \
                from None
    where = f"dask scheduler {args.scheduler}" if client is not None else "local processes"
    resuming = (" (resuming it)" if Path(out).exists() else " (not found: a new sweep)") \
        if args.resume else ""
    from ..lap import describe

    kind = "one at a time" if args.design == "oat" else "grid"
    what = describe(problem.vehicle.model, args.method, args.line)
    print(f"sweep of {n_variants} variants ({what}; {kind}) on {where} -> {out}{resuming}",
          flush=True)
    try:
        table = problem.sweep(params, method=args.method, design_kind=args.design,
                              line=args.line, executor=client, out=out,
                              resume=bool(args.resume), chunk_size=args.chunk_size)
    finally:
        if client is not None:
            client.close()
    ok = sum(1 for r in table.rows if r.get("success"))
    print(f"{len(table)} variants ({ok} ok) in {table.wall_time:.2f} s -> {out}")
    print(sweep_table(table, list(base), args.design, base))
    failed = table.failed()
    shown = 20  # one line per failed variant, up to this many
    names = list(base)
    for r in failed[:shown]:
        vals = ", ".join(f"{n}={r[n]:g}" for n in ([r[VARIES]] if VARIES in r else names))
        text = " ".join(str(r.get("message") or "").split())
        msg = f"olap: warning: variant {r.get('variant')} ({vals}) {r.get('status')}: {text}"
        print(msg if len(msg) <= 160 else msg[:157] + "...", file=sys.stderr)
    if len(failed) > shown:
        print(f"olap: warning: ... and {len(failed) - shown} more failed variants (columns "
              f"status and message of {out})", file=sys.stderr)
    lost = sum(1 for r in failed if r.get("status") == LOST)
    if lost:
        print(f"olap: warning: {lost} variant(s) lost with their workers: run the same command "
              f"with --resume {out} to run them again", file=sys.stderr)
    if table.rows and len(failed) == len(table.rows):
        raise SolverError(f"all {len(table.rows)} variants failed (first: "
                          f"{' '.join(str(failed[0].get('message') or '').split())[:100]}); "
                          f"see {out}")
    return 0


def cmd_stint(args) -> int:
    """``olap stint PROBLEM [--laps N] [--energy KWH | --fuel L] ...``: plan, print the lap
    table and the totals against the baselines, write ``--out``/stint.csv, stint.png and
    lap_NN.csv. A car with powertrain states carries them from lap to lap (``--start``; no
    allowance, no baselines). An unconverged lap is an error (exit 2) and writes nothing,
    after the table of the laps before it; Ctrl-C stops at once (exit 130) and writes
    nothing."""
    from ..planning.stint import make_spec, settings_from, strategy_label
    from ..plots import write_stint

    out = Path(args.out)
    fileio.check_writable(out)
    path = args.problem or default_problem_path()
    problem = Problem.from_toml(path, ds=args.ds, track=args.track, vehicle=args.vehicle,
                                overrides=args.overrides, stint=True)
    kw = settings_from(args, problem.stint_table, problem.vehicle, str(path))
    make_spec(problem.vehicle, **{k: v for k, v in kw.items() if k != "anchors"})  # errors first
    if problem.solver.get("method") == "qss":
        print("method: olap stint plans with the OCP ([solver] method = 'qss' is for olap solve)")
    for key in BUDGET_KEYS:
        if key in problem.solver:
            warnings.warn(f"[solver] {key} is a per-lap budget: olap stint plans the "
                          f"budgets itself, it does not apply", OlapWarning)
    tr, car = problem.track, problem.vehicle
    line = args.line or problem.solver.get("line", "fixed")
    print(f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m, {line} line; "
          f"{car.name}, {car.mass:g} kg at the start")
    with progress.ipopt_lines("OCP"):
        result = problem.stint(line=line, compare=not args.no_compare,
                               progress=lambda text: print(text, flush=True), **kw)
    print()
    print(result.table())
    print()
    print(result.totals())
    if not result.success:
        raise SolverError(f"the plan failed: {result.message}")
    print(f"planned in {result.wall_time:.1f} s ({result.solves} OCP solves); total "
          f"{format_time(result.total_time)}")
    for name, st in result.baselines.items():
        if not st.success:
            warnings.warn(f"baseline '{strategy_label(name)}': {st.status}: {st.message}",
                          OlapWarning)
    write_stint(result, out)
    print(f"wrote {out}/ (stint.csv, stint.png, lap_*.csv)")
    return 0


def cmd_gradients(args) -> int:
    if args.plot:
        fileio.check_file_writable(args.plot)
    problem = load_problem(args)
    opts = problem.ocp_options()
    if "energy_budget" in opts:
        warnings.warn("gradients are of the minimum-time lap: the problem's [solver] "
                      "energy_budget_kwh does not apply", OlapWarning)
    with progress.bar(2, "gradients", unit="step") as bar, progress.ipopt_lines("OCP"):
        g = problem.gradients(args.param, line=args.line, progress=lambda step: bar.update())
    from ..lap.energy import energy

    print(f"{problem.name}: {g.lap.label}, lap "
          f"{format_time(g.time)}, store energy {g.energy / 3.6e6:.3f} kWh "
          f"(solve {g.lap.solve_time:.2f} s, sensitivities {g.wall_time:.2f} s)")
    print(f"E and dE/dp: the lap's store energy through the tyres' losses and the loss chain "
          f"(olap.energy: {energy(g.lap).store / 3.6e6:.3f} kWh)")
    print(g.table())
    if args.plot:
        from ..plots import write_tornado

        write_tornado(g, args.plot)
        print(f"wrote {args.plot}")
    return 0
