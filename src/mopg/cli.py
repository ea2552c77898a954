"""The ``mopg`` command line: ``evaluate`` a policy, ``run`` an algorithm.

Bad input gives one line ``mopg: error: ...`` on stderr and exit status 2, never a traceback
(set ``MOPG_DEBUG=1`` to see one) and never a half-written file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from mopg import __version__

#: Options whose value may start with '-' (negative numbers): ``--theta -0.5,-0.5`` is rewritten
#: to ``--theta=-0.5,-0.5`` before argparse sees it.
_VALUE_OPTIONS = ("--theta", "--t")


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise CLIError(f"{message} (see '{self.prog} --help')")


def _join_value_options(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for tok in it:
        if tok in _VALUE_OPTIONS:
            nxt = next(it, None)
            if nxt is None or nxt.startswith("--"):
                example = "-0.5,-0.5" if tok == "--theta" else "0.25"
                raise CLIError(f"{tok} needs a value, e.g. {tok} {example}")
            out.append(f"{tok}={nxt}")
        else:
            out.append(tok)
    return out


def _parse_theta(text: str, flag: str = "--theta") -> np.ndarray:
    """Comma-separated finite numbers of option ``flag`` (``--theta``, ``--t``)."""
    parts = [p.strip() for p in text.split(",")]
    example = "-0.5,-0.5" if flag == "--theta" else "0.25"
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise CLIError(
            f"malformed {flag} {text!r}: expected comma-separated numbers, e.g. {flag} {example}"
        ) from None
    if not all(math.isfinite(v) for v in values):
        raise CLIError(f"{flag} {text!r} contains a non-finite value (nan or inf)")
    return np.asarray(values)


def _int_at_least(name: str, low: int):
    """An argparse type: an integer ``>= low`` (1: "a positive integer", 0: "non-negative")."""
    kind = "a positive integer" if low == 1 else "a non-negative integer"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low or "_" in text:
            raise argparse.ArgumentTypeError(f"{name} must be {kind}, got {text!r}")
        return value

    return parse


def _positive_int(name: str):
    return _int_at_least(name, 1)


_seed = _int_at_least("seed", 0)


#: ``mopg evaluate RUN_DIR --protocol``: the run's own evaluation or MORL-Baselines'
#: (:data:`mopg.experiments.runner.PROTOCOLS`, not imported here: the CLI's start-up).
PROTOCOLS = ("mopg", "morl")


def _file(text: str) -> str:
    """An argparse type: a non-empty output file name."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--out must name a file, got ''")
    return text


def _directory(text: str) -> str:
    """An argparse type: a non-empty output directory (``--out ""`` is an error, not the default)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--out must name a directory, got ''")
    return text


def _parse_domain_sets(domain: str, sets: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` options of the domain called ``domain``, each VALUE parsed by the type of
    its option as ``mopg run --set`` does (:func:`mopg.params.parse_text`; an untyped option:
    JSON, else the text). A key the domain does not take is refused with the valid ones."""
    from mopg.domains import domain_class  # deferred: the CLI's start-up
    from mopg.experiments.configs import domain_option_types  # deferred: the CLI's start-up
    from mopg.params import parse_text  # deferred: the CLI's start-up

    if not sets:
        return {}
    cls = domain_class(domain)
    valid = ", ".join(domain_option_types(cls)) or "none"
    taken = domain_option_types(cls, hidden=True)  # a domain that is no dataclass: any key
    fixed = {"name"} | ({"q"} & set(getattr(cls, "hidden_options", ())))  # by the name
    options: dict[str, Any] = {}
    for item in sets:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CLIError(f"malformed --set {item!r}: expected key=value")
        if key in fixed:
            raise CLIError(f"--set {key}=... : the domain name {domain!r} fixes {key}; "
                           f"valid options: {valid}")  # fmt: skip
        if dataclasses.is_dataclass(cls) and key not in taken:
            raise CLIError(f"unknown option {key!r} of domain {domain!r} in --set; "
                           f"valid options: {valid}")  # fmt: skip
        options[key] = parse_text(text, taken.get(key, Any), key)
    return options


def _add_sets(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument(
        "--set", dest="sets", metavar="KEY=VALUE", nargs="+", action="extend", default=[],
        help=help_text,
    )  # fmt: skip


def _domain_command(sub: Any, name: str, help_text: str, description: str) -> Any:
    """A subcommand whose first argument is a domain name."""
    parser = sub.add_parser(name, help=help_text, description=description)
    parser.add_argument("domain", metavar="DOMAIN", help="domain name, e.g. lqg2, lqg3, dam2")
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mopg",
        description="Multi-objective policy gradient: Pareto fronts of policies with RA, PFA and "
        "PMGA on the LQG and water-reservoir domains (Parisi et al., ADPRL 2014).",
    )
    parser.add_argument("--version", action="version", version=f"mopg {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    ev = _domain_command(
        sub, "evaluate", "evaluate one policy: exact closed form or Monte-Carlo returns",
        "Print one JSON object with the returns J of the policy theta. For lqgQ, --theta holds "
        "Q values (diagonal K) or Q*Q values (full K, column-major). With a run directory "
        "(written by 'mopg run') instead of DOMAIN, re-evaluate every policy of the run on its "
        "own domain, features and sigma (default: the run's evaluation episodes); with "
        "--protocol morl (gym runs), by MORL-Baselines' protocol: the mean actions, 5 episodes "
        "each, discounted returns (gamma 0.99) and undiscounted sums, hypervolume, expected "
        "utility and cardinality.",
    )  # fmt: skip
    ev.add_argument("--theta", help="comma-separated policy parameters (required with DOMAIN)")
    ev.add_argument("--deterministic", action="store_true",
                    help="gym domains: take the mean action (no exploration noise)")  # fmt: skip
    mode = ev.add_mutually_exclusive_group()
    mode.add_argument("--exact", action="store_true", help="closed-form (infinite-horizon) J")
    mode.add_argument(
        "--episodes", type=_positive_int("--episodes"), help="Monte-Carlo J from N episodes"
    )
    ev.add_argument("--seed", type=_seed, default=None,
                    help="random seed (sampled; default 0, with --protocol morl the run's)")  # fmt: skip
    ev.add_argument("--protocol", choices=PROTOCOLS, default=None,
                    help="with a run directory: mopg (default), the run's own evaluation; morl, "
                    "MORL-Baselines' (gym runs; --episodes default 5)")  # fmt: skip
    ev.add_argument("--out", metavar="FILE", type=_file,
                    help="also write the JSON object to FILE (whole, never half-written)")  # fmt: skip
    ev.add_argument(
        "--horizon", type=_positive_int("--horizon"), help="episode length (default: the domain's)"
    )
    ev.add_argument(
        "--grad", action="store_true", help="also print the Jacobian DJ (and with --exact, HJ)"
    )
    _add_sets(ev, "a domain option (e.g. gym:ENV_ID features, centres, widths, env_kwargs; "
              "VALUE is JSON, else a string); repeatable")  # fmt: skip

    run = _domain_command(
        sub, "run", "run an algorithm and write DIR/result.json and DIR/front.csv",
        "Run ALGORITHM on DOMAIN and write DIR/result.json (summary, metrics, config) and "
        "DIR/front.csv (J1..Jq then the policy parameters, one row per solution).",
    )  # fmt: skip
    run.add_argument("algorithm", metavar="ALGORITHM", help="algorithm name, e.g. ws")
    run.add_argument("--setting", help="exact or sampled (default: the algorithm's first)")
    run.add_argument("--seed", type=_seed, default=None, help="random seed (default 0)")
    run.add_argument(
        "--out", metavar="DIR", type=_directory,
        help="output directory, written whole: a previous run there is replaced "
        "(default runs/DOMAIN-ALGO-SETTING-sSEED)",
    )  # fmt: skip
    _add_sets(run, "override a config value (see --show-config); repeatable")
    run.add_argument("--config", metavar="FILE", help="JSON or TOML file with config overrides")
    run.add_argument(
        "--show-config", action="store_true", help="print the full configuration and exit"
    )
    desc = _domain_command(
        sub, "describe", "print a domain's spaces, objectives, features and theta length",
        "Print one JSON object describing DOMAIN: for gym:ENV_ID the observation, action and "
        "reward spaces, the returns, the policy features, the length and layout of theta, the "
        "points and the algorithms that run on it.",
    )  # fmt: skip
    _add_sets(desc, "a domain option (as for evaluate); repeatable")
    qry = sub.add_parser(
        "query",
        help="policy parameters and returns of a saved PMGA front at any t",
        description="Reload the continuous front of a PMGA run directory and print one JSON "
        "object with the policy parameters theta and the returns J at each requested t "
        "(exact on the LQG; the evaluation protocol by simulation on the reservoir).",
    )
    qry.add_argument("run_dir", metavar="DIR", help="a directory written by 'mopg run ... pmga'")
    qry.add_argument("--t", dest="ts", action="append", required=True, metavar="T",
                     help="a point of the generative space: t for 2 objectives, t1,t2 for 3; "
                     "repeatable")  # fmt: skip
    qry.add_argument("--episodes", type=_positive_int("--episodes"), default=10_000,
                     help="evaluation episodes on sampled domains (default 10000)")  # fmt: skip
    from mopg.plotting import add_plot_parser  # deferred: the CLI's start-up

    add_plot_parser(sub)
    bench = sub.add_parser(
        "bench", help="measure throughput and scaling as ratios within one run (mopg.bench)",
        description="Reservoir sampling against the RNG floor and MO-Gymnasium's loop, LQG "
        "sampling against a per-episode loop, exact-oracle policies/s, one Table I row, one "
        "PMGA iteration and log-log scaling slopes, all measured in one run.",
    )  # fmt: skip
    bench.add_argument("--quick", action="store_true", help="smaller sizes (well under a minute)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    rep = sub.add_parser(
        "reproduce",
        help="reproduce a table of the paper (mean ± std over seeds beside the paper's values) "
        "or its figures",
        description="Run every cell of a paper table (each seed a separate, cached run under "
        "DIR/cache, so an interrupted reproduction resumes) and print it as markdown; also "
        "written to DIR/TABLE.md and DIR/TABLE.json. 'figures' draws Figures 6-8 of the paper "
        "into DIR/figures/ (fig6a.png ... fig8.png), reusing the tables' cached runs.",
    )
    rep.add_argument("table", metavar="TABLE",
                     help="table1 (LQG), table2 (reservoir), table3 (PMGA sample complexity), "
                     "mujoco (MO-MuJoCo fronts, MORL-Baselines' protocol; needs mopg[mujoco]) "
                     "or figures (Figs. 6-8)")  # fmt: skip
    rep.add_argument("--workers", type=_positive_int("--workers"), default=None,
                     help="parallel runs (default: the number of CPUs; with Ray, the cluster's)")  # fmt: skip
    rep.add_argument("--seeds", type=_positive_int("--seeds"),
                     help="seeds per sampled cell (default: the paper's 10)")  # fmt: skip
    rep.add_argument("--out", metavar="DIR", type=_directory, default="runs",
                     help="output directory (default runs)")  # fmt: skip
    rep.add_argument("--only", nargs="+", default=[], metavar="TEXT",
                     help="only the cells whose label contains TEXT (e.g. 'RA ex.'); a whole label selects that cell alone")  # fmt: skip
    rep.add_argument("--backend", choices=("local", "ray"), default="local",
                     help="local processes (default) or Ray; the numbers do not depend on it")  # fmt: skip
    rep.add_argument("--address", metavar="ADDR",
                     help="with --backend ray: join the running Ray cluster at ADDR (host:port, "
                     "or auto; default $RAY_ADDRESS, else a private local Ray)")  # fmt: skip
    rep.add_argument("--quiet", action="store_true",
                     help="no progress (default: a bar on a terminal, else a line per run)")  # fmt: skip
    rep.add_argument("--fresh", action="store_true",
                     help="compute again, and replace, the cached runs another version of "
                     "mopg's code made (the cache is keyed by the configuration, not by the "
                     "code: after an upgrade that changes results, the earlier runs would be "
                     "served); resumable like any reproduction")  # fmt: skip
    return parser


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if args.table == "figures":  # same call as a table: one seed per run, images, cached runs
        from mopg.figures import reproduce_figures as reproduce  # deferred: the CLI's start-up
    else:
        from mopg.experiments.tables import reproduce  # deferred: the CLI's start-up

    from mopg.experiments.tables import Progress  # deferred: the CLI's start-up

    if args.address and args.backend != "ray":
        raise CLIError("--address applies to --backend ray only")
    extra: dict[str, Any] = {}
    if args.address and args.table != "figures":
        extra["address"] = args.address
    progress = Progress(quiet=args.quiet, desc=args.table)
    saved = os.environ.get("RAY_ADDRESS")
    try:
        if args.address and args.table == "figures":  # run_many reads it
            os.environ["RAY_ADDRESS"] = args.address
        text = reproduce(
            args.table, out_dir=args.out, workers=args.workers, seeds=args.seeds,
            only=args.only, backend=args.backend, progress=progress, fresh=args.fresh, **extra,
        )  # fmt: skip
    finally:
        progress.close()
        if args.address and args.table == "figures":
            if saved is None:
                os.environ.pop("RAY_ADDRESS", None)
            else:
                os.environ["RAY_ADDRESS"] = saved
    print(text)
    return 0


def _cmd_query(args: argparse.Namespace) -> int:
    from mopg.experiments.fronts import load_front  # deferred: the CLI's start-up

    parsed = [_parse_theta(t, "--t") for t in args.ts]  # before the front: --t nan names --t
    front = load_front(args.run_dir)
    if len({len(p) for p in parsed}) > 1:
        raise CLIError(f"every --t takes {front.b} value(s) for this front; they differ in length")
    points = np.array(parsed, dtype=float)
    if points.shape[1] != front.b:
        raise CLIError(
            f"--t takes {front.b} value(s) per point for this front, got {points.shape[1]}"
        )
    for text, t in zip(args.ts, parsed, strict=True):
        if np.any(t < -1e-12) or t.sum() > 1 + 1e-12:  # the front's own tolerance
            where = "[0, 1]" if front.b == 1 else f"the {front.b}-simplex (t >= 0, sum(t) <= 1)"
            raise CLIError(f"--t {text!r} is out of range: t must lie in {where}")
    out = {
        "run": str(args.run_dir),
        "t": points.tolist(),
        "theta": front.theta(points).tolist(),
        "J": front.J(points, episodes=args.episodes).tolist(),
    }
    print(json.dumps(out))
    return 0


def _cmd_describe(args: argparse.Namespace) -> int:
    from mopg.domains import make_domain  # deferred: the CLI's start-up
    from mopg.experiments.defaults import settings  # deferred: the CLI's start-up
    from mopg.simulator import Described  # deferred: the CLI's start-up

    domain = make_domain(args.domain, **_parse_domain_sets(args.domain, args.sets))
    out = domain.describe() if isinstance(domain, Described) else {"domain": domain.name}
    if isinstance(domain, Described):
        out["algorithms"] = {a: list(settings(type(domain), a)) for a in ("ra", "pfa", "pmga")}
    print(json.dumps(out))
    domain.close()
    return 0


def _print_result(out: dict[str, Any], path: str | None) -> None:
    """Print ``out`` as one JSON line and, with ``--out``, write it to ``path`` atomically."""
    text = json.dumps(out)
    if path is not None:
        from mopg.io import write_bytes_atomically  # deferred: the CLI's start-up

        write_bytes_atomically(path, (text + "\n").encode("utf-8"))
    print(text)


def _cmd_evaluate_run(args: argparse.Namespace) -> int:
    from mopg.experiments.rundirs import load_run  # deferred: the CLI's start-up
    from mopg.experiments.runner import reevaluate_run  # deferred: the CLI's start-up

    for flag, value in (("--theta", args.theta), ("--exact", args.exact or None),
                        ("--horizon", args.horizon), ("--set", args.sets or None),
                        ("--grad", args.grad or None)):  # fmt: skip
        if value is not None:
            raise CLIError(f"{flag} does not apply to a run directory (its config fixes it)")
    protocol = args.protocol or "mopg"
    seed = args.seed
    if seed is None:  # MORL-Baselines' protocol repeats the run's own morl_eval by default
        seed = int(load_run(args.domain).summary.get("seed", 0)) if protocol == "morl" else 0
    out = reevaluate_run(args.domain, episodes=args.episodes, seed=seed,
                         deterministic=args.deterministic, protocol=protocol)  # fmt: skip
    _print_result(out, args.out)
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from mopg.domains import make_domain  # deferred: the CLI's start-up
    from mopg.experiments import guards  # deferred: the CLI's start-up
    from mopg.experiments.bindings import policy_oracle  # deferred: the CLI's start-up

    if args.out is not None and os.path.isdir(args.out):  # before any work
        raise CLIError(f"--out {args.out!r} is a directory; name a file")
    if os.path.isdir(args.domain):
        return _cmd_evaluate_run(args)
    if args.protocol is not None:
        raise CLIError("--protocol applies to a run directory only (mopg evaluate RUN_DIR "
                       "--protocol morl)")  # fmt: skip
    if args.seed is None:
        args.seed = 0
    if args.theta is None:
        raise CLIError("evaluate DOMAIN needs --theta (its length: 'mopg describe DOMAIN')")
    if not args.exact and args.episodes is None:
        raise CLIError("evaluate DOMAIN needs --exact or --episodes N")
    if args.episodes is not None and args.episodes < 2:  # its standard errors need two
        raise CLIError(
            f"evaluate DOMAIN needs --episodes >= 2 (standard errors), got {args.episodes}"
        )
    theta = _parse_theta(args.theta)
    if args.exact and args.horizon is not None:
        raise CLIError(
            "--horizon applies to --episodes only (--exact is the infinite-horizon value)"
        )
    options = _parse_domain_sets(args.domain, args.sets)
    domain = make_domain(args.domain, **options)
    oracle, info = policy_oracle(
        domain, theta.size, exact=args.exact, episodes=args.episodes, horizon=args.horizon,
        deterministic=args.deterministic,
    )  # fmt: skip
    out: dict[str, Any] = {"domain": args.domain}
    if "structure" in info:
        out["structure"] = info.pop("structure")
    out["theta"] = theta.tolist()
    out.update(info)
    if args.exact:
        est = oracle(theta[None], order=2 if args.grad else 0)
    else:
        out["seed"] = args.seed
        horizon = out.get("horizon")  # a rollout holds 16 bytes per step of it (step weights)
        if isinstance(horizon, int):
            flag = "--horizon" if args.horizon is not None else "the domain option horizon"
            guards.check_memory(16 * horizon, f"a rollout of {flag} {horizon}",
                                hint="use a shorter horizon")  # fmt: skip
        nbytes = guards.rollout_bytes(1, args.episodes, n_obj=oracle.n_obj, dim=oracle.dim)
        guards.check_memory(nbytes, f"--episodes {args.episodes}")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # checked below
            est = oracle(
                theta[None], order=1 if args.grad else 0, rng=np.random.default_rng(args.seed)
            )
        guards.check_estimate(domain, theta, str(out.get("structure", "policy")), est)
    domain.close()
    out["J"] = est.J[0].tolist()
    if est.J_se is not None:
        out["J_se"] = est.J_se[0].tolist()
        out["samples"] = est.samples
    if args.grad and est.DJ is not None:
        out["DJ"] = est.DJ[0].tolist()
    if args.grad and est.HJ is not None:
        out["HJ"] = est.HJ[0].tolist()
    _print_result(out, args.out)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from mopg.experiments import runner  # deferred: the CLI's start-up
    from mopg.experiments.configs import load_config_file, resolve  # deferred: the CLI's start-up
    from mopg.io import check_output_directory, to_json  # deferred: the CLI's start-up

    data = load_config_file(args.config) if args.config else {}
    rc = resolve(args.domain, args.algorithm, setting=args.setting, seed=args.seed,
                 values=data, sets=args.sets)  # fmt: skip
    if args.show_config:
        print(to_json(rc.to_dict()))
        rc.domain.close()
        return 0
    out_dir = args.out or os.path.join(
        "runs", f"{args.domain}-{args.algorithm}-{rc.setting}-s{rc.seed}"
    )
    check_output_directory(out_dir, runner.replaceable_run_directory)  # before any work
    output = runner.run(rc)
    path = runner.write_run(out_dir, output)
    s = output.summary
    loss = "n/a" if s["loss"] is None else f"{s['loss']:.6g}"
    hv = "n/a" if s["hypervolume"] is None else f"{s['hypervolume']:.6g}"
    print(
        f"{s['domain']} {s['algorithm']} ({s['setting']}, seed {s['seed']}): "
        f"{s['solutions']} solutions, loss {loss}, hypervolume {hv}, "
        f"{s['iterations']} iterations, {s['samples']} samples, {s['wall_seconds']:.2f} s -> {path}"
    )
    return 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: workers are stopped, finished runs stay cached."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mopg`` console script.

    Exit status 0, 2 for bad input (one line ``mopg: error: ...``), 1 for a failure that is not
    the input's (a worker killed, out of memory, an I/O error), 130 on Ctrl-C and 143 on SIGTERM
    (one line; a reproduction's finished runs stay cached, so rerunning it resumes).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _dispatch(parser, argv)
    except KeyboardInterrupt as exc:
        if os.environ.get("MOPG_DEBUG"):
            raise
        text = " ".join(str(exc).split())
        print(f"mopg: {text or 'interrupted'}", file=sys.stderr)
        return 143 if isinstance(exc, _Terminated) or _terminated(exc) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _terminated(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while handling a SIGTERM (:class:`_Terminated`)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, _Terminated):
            return True
        seen = seen.__context__
    return False


def _dispatch(parser: argparse.ArgumentParser, argv: list[str]) -> int:
    try:
        args = parser.parse_args(_join_value_options(argv))
        if args.command == "evaluate":
            return _cmd_evaluate(args)
        if args.command == "reproduce":
            return _cmd_reproduce(args)
        if args.command == "query":
            return _cmd_query(args)
        if args.command == "bench":
            from mopg.bench import main as bench_main  # deferred: only mopg bench needs it

            return bench_main(quick=args.quick, as_json=args.json)
        if args.command == "describe":
            return _cmd_describe(args)
        if args.command == "plot":
            from mopg.plotting import cmd_plot  # deferred: the CLI's start-up

            return cmd_plot(args)
        return _cmd_run(args)
    except BrokenPipeError:  # e.g. `mopg run ... --show-config | head`
        sys.stdout = open(os.devnull, "w")
        return 0
    except (CLIError, ValueError, ArithmeticError) as exc:
        if os.environ.get("MOPG_DEBUG"):
            raise
        msg = " ".join(str(exc).split())
        print(f"mopg: error: {msg}", file=sys.stderr)
        return 2
    except (MemoryError, RuntimeError, OSError) as exc:  # not the input's fault: exit 1
        if os.environ.get("MOPG_DEBUG"):
            raise
        msg = " ".join(str(exc).split()) or type(exc).__name__
        kind = "out of memory: " if isinstance(exc, MemoryError) else ""
        print(f"mopg: error: {kind}{msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
