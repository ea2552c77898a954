"""MORL-Baselines' CAPQL and PGMORL on an MO-Gymnasium environment, scored by mopg's own code.

``python benchmarks/peers.py --algo capql|pgmorl --env ENV_ID --seed N (--steps S | --wall SECONDS)
[--out DIR] [--threads 1] [--front-weights 100] [--verbose]`` trains MORL-Baselines' algorithm
(called, not copied: ``morl_baselines.multi_policy.capql.capql.CAPQL`` and
``morl_baselines.multi_policy.pgmorl.pgmorl.PGMORL``, built as MORL-Baselines' benchmark launcher
``experiments/benchmark/launch_experiment.py`` builds them: the constructors' defaults, ``gamma``
0.99, PGMORL's ``origin`` the reference point) and scores its final policies with
:func:`mopg.domains.gym.morl_protocol` — MORL-Baselines' evaluation protocol as mopg implements it
(docs/methods.md §15): 5 seeded episodes per policy, discounted returns γ = 0.99, the
non-dominated filter, the hypervolume against the reference point of
:meth:`~mopg.domains.gym.GymDomain.protocol_ref_point` (MORL-Baselines' (−100, −100) on the
MuJoCo bodies), EUM over its 50 equally spaced weights, cardinality, and the undiscounted sums
beside. The policies:

* **CAPQL** — one weight-conditioned network; its policies are ``CAPQL.eval(obs, w)`` (the tanh of
  the mean action) for the ``--front-weights`` (100, ``CAPQL.train``'s
  ``num_eval_weights_for_front``) equally spaced weights its own evaluation uses
  (:func:`mopg.domains.gym.equally_spaced_weights`, pymoo's s-energy directions, seed 42);
* **PGMORL** — the agents of its Pareto archive (``PGMORL.archive.individuals``), each acting by
  ``MOPPO.eval`` (a sampled action on the raw observation, as PGMORL evaluates its population on
  the plain environment the launcher gives it; torch is seeded before the protocol, so the
  numbers repeat). When the budget ends PGMORL inside a generation, its current agents are first
  evaluated into the archive by PGMORL's own end-of-generation evaluation.

Budgets: ``--steps S`` is exactly ``S`` training environment steps (PGMORL steps its 4 vector
environments at once: ``S`` must be a multiple of 4; PGMORL also ends by itself, at the end of the
first generation that completes ``max(S // 49,152, 100)`` iterations of its 6 agents × 4 × 2,048
steps); ``--wall SECONDS`` stops training at the first environment step after that much wall
time and records the steps done.
The training environment's ``step`` is metered (counted; the stop is an exception raised in it).

Output, written whole (``mopg.io.write_directory_atomically``: a temporary directory renamed
into place): ``DIR/result.json`` (method, env, seed, env steps, training and evaluation wall and
CPU seconds, hypervolume, EUM, cardinality, best forward return, every policy's discounted and
summed returns, the front, the configuration, versions) and ``DIR/front.csv`` (``J1..Jq``, the
discounted returns of every scored policy, one row each), which ``mopg plot DIR`` draws.
Bad input gives one line ``peers.py: error: ...`` and exit status 2, and writes nothing.
Needs the ``peers`` extra (benchmarks/README.md, "MORL-Baselines side by side").
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

# MORL-Baselines imports wandb and pygame at module level: no network, no greeting, no prompt
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np

from mopg import __version__ as mopg_version
from mopg.domains.gym import (
    GymDomain,
    equally_spaced_weights,
    make_gym_domain,
    morl_protocol,
)
from mopg.domains.gym.envs import MissingExtraError
from mopg.domains.gym.evaluation import PROTOCOL_GAMMA
from mopg.experiments.runner import replaceable_run_directory
from mopg.experiments.tables.formatting import best_forward_return
from mopg.io import check_output_directory, front_csv, to_json, write_directory_atomically

ALGOS = ("capql", "pgmorl")
#: CAPQL's front: ``CAPQL.train``'s ``num_eval_weights_for_front`` default.
CAPQL_FRONT_WEIGHTS = 100
#: PGMORL's vector environments (its ``num_envs`` default): steps are taken this many at a time.
PGMORL_ENVS = 4
#: The discount both algorithms learn with: MORL-Baselines' launcher passes ``--gamma``, 0.99 on
#: the published MuJoCo runs, which is also its protocol's (mopg's ``PROTOCOL_GAMMA``).
GAMMA = PROTOCOL_GAMMA
#: ``total_timesteps`` under ``--wall``: more than any run reaches; the clock stops it.
UNBOUNDED = 10**12
INSTALL = "pip install -e '.[mujoco,peers]' after torch==2.13.0 (benchmarks/README.md)"


class BadInput(ValueError):
    """A user error: one line on stderr, exit status 2, nothing written."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise BadInput(f"{message} (see '{self.prog} --help')")


def _count(name: str, minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{name} must be >= {minimum}, got {value}")
        return value

    return parse


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--wall must be a number of seconds, got {text!r}"
        ) from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"--wall must be a positive finite number, got {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="peers.py",
        description="Train MORL-Baselines' CAPQL or PGMORL on an MO-Gymnasium environment and "
        "score its final policies with mopg's MORL-Baselines protocol.",
    )
    p.add_argument("--algo", required=True, choices=ALGOS, help="the MORL-Baselines algorithm")
    p.add_argument(
        "--env",
        required=True,
        metavar="ENV_ID",
        help="an MO-Gymnasium id with a continuous action space, e.g. mo-hopper-2d-v4",
    )
    p.add_argument("--seed", type=_count("--seed", 0), default=0, help="seed (default 0)")
    budget = p.add_mutually_exclusive_group(required=True)
    budget.add_argument("--steps", type=_count("--steps", 1), help="training environment steps")
    budget.add_argument(
        "--wall",
        type=_seconds,
        metavar="SECONDS",
        help="training wall seconds; the steps done are recorded",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="run directory (default runs/peers-ALGO-ENV-sSEED), written whole",
    )
    p.add_argument(
        "--threads",
        type=_count("--threads", 1),
        default=1,
        help="torch (and BLAS) threads (default 1: one core)",
    )
    p.add_argument(
        "--front-weights",
        type=_count("--front-weights", 1),
        default=None,
        help=f"CAPQL only: weights of its front (default {CAPQL_FRONT_WEIGHTS})",
    )
    p.add_argument("--verbose", action="store_true", help="show MORL-Baselines' own prints")
    return p


# ------------------------------------------------------------------------------ checks
@dataclass(frozen=True)
class Request:
    """A checked command line."""

    algo: str
    env_id: str
    seed: int
    steps: int | None
    wall: float | None
    out: Path
    threads: int
    front_weights: int
    verbose: bool


def check_env(env_id: str, algo: str) -> GymDomain:
    """The mopg domain of ``env_id`` (its protocol environment, horizon and reference points),
    or a one-line :class:`BadInput` naming what the algorithm cannot take."""
    try:
        with warnings.catch_warnings():  # e.g. Gymnasium's "v4 is out of date"
            warnings.simplefilter("ignore")
            domain = make_gym_domain(env_id)
    except (ImportError, ValueError) as exc:  # mopg's one-line messages (unknown id, spaces)
        raise BadInput(" ".join(str(exc).split())) from None
    try:
        if algo == "capql" and not (
            np.all(np.isfinite(domain.action_low)) and np.all(np.isfinite(domain.action_high))
        ):
            raise BadInput(f"CAPQL needs a bounded action space (it scales a tanh onto it); "
                           f"{domain.env_id} has [{domain.action_low}, {domain.action_high}]")  # fmt: skip
        if algo == "pgmorl" and domain.n_obj not in (2, 3):
            raise BadInput(f"PGMORL takes 2 or 3 objectives; {domain.env_id} has {domain.n_obj}")
        if algo == "pgmorl" and domain.protocol_ref_point(GAMMA)[0] is None:
            raise BadInput(f"PGMORL needs a reference point (its origin); {domain.env_id} has none")
    except BaseException:
        domain.close()
        raise
    return domain


def check_morl_baselines() -> str:
    """MORL-Baselines' version, or a one-line :class:`BadInput` saying how to install it."""
    try:
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                import morl_baselines  # deferred: the optional peers extra
                import torch  # noqa: F401  deferred: the optional peers extra
                from morl_baselines.multi_policy.capql.capql import CAPQL  # noqa: F401
                from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL  # noqa: F401
    except ImportError as exc:
        raise BadInput(
            f"morl-baselines is not installed ({' '.join(str(exc).split())}); accepted: "
            f"morl-baselines>=1.3,<1.4 with torch==2.13.0 — {INSTALL}"
        ) from None
    return str(morl_baselines.__version__)


def check_request(argv: Sequence[str] | None) -> tuple[Request, GymDomain]:
    """The checked command line and the environment's domain; :class:`BadInput` otherwise.
    Nothing is written, and nothing is trained, before every check has passed."""
    args = parser().parse_args(argv)
    if args.front_weights is not None and args.algo != "capql":
        raise BadInput(f"--front-weights applies to --algo capql only (got --algo {args.algo})")
    if args.algo == "pgmorl" and args.steps is not None and args.steps % PGMORL_ENVS:
        raise BadInput(f"PGMORL steps its {PGMORL_ENVS} environments together: --steps must be a "
                       f"multiple of {PGMORL_ENVS}, got {args.steps}")  # fmt: skip
    env_id = args.env.removeprefix("gym:")
    out = Path(args.out if args.out is not None
               else f"runs/peers-{args.algo}-{env_id}-s{args.seed}")  # fmt: skip
    try:
        check_output_directory(out, replaceable_run_directory)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    domain = check_env(env_id, args.algo)
    try:
        if args.front_weights is not None:  # the weights' own check, before any training
            try:
                equally_spaced_weights(domain.n_obj, args.front_weights)
            except MissingExtraError as exc:  # pymoo absent: say that, not a count
                raise BadInput(str(exc)) from None
            except ValueError as exc:
                raise BadInput(
                    f"--front-weights must be at least the {domain.n_obj} objectives "
                    f"of {domain.env_id} ({exc})"
                ) from None
        check_morl_baselines()
    except BaseException:
        domain.close()
        raise
    request = Request(args.algo, domain.env_id, args.seed, args.steps, args.wall, out,
                      args.threads, args.front_weights or CAPQL_FRONT_WEIGHTS, args.verbose)  # fmt: skip
    return request, domain


# ------------------------------------------------------------------------------ training
class BudgetSpent(Exception):
    """Raised by a metered ``step`` once the budget is spent: it ends MORL-Baselines' ``train``."""


@dataclass
class Meter:
    """Counts the training environment steps and ends training at ``steps`` or ``wall``."""

    steps: int | None
    wall: float | None
    done: int = 0
    stopped_by: str | None = None
    start: float = field(default_factory=time.perf_counter)
    seconds: float = 0.0  # from restart() to stop(): the training loop's wall time

    def restart(self) -> None:
        self.start, self.done = time.perf_counter(), 0

    def stop(self, why: str) -> None:
        self.seconds = time.perf_counter() - self.start
        self.stopped_by = self.stopped_by or why

    def wrap(self, step: Callable[[Any], Any], width: int = 1) -> Callable[[Any], Any]:
        """``step`` counted ``width`` environment steps a call, refused past the budget."""

        def metered(action: Any) -> Any:
            if self.steps is not None and self.done + width > self.steps:
                self.stopped_by = "steps"
                raise BudgetSpent
            if self.wall is not None and time.perf_counter() - self.start >= self.wall:
                self.stopped_by = "wall"
                raise BudgetSpent
            out = step(action)
            self.done += width
            return out

        return metered


def _counted(env: Any, counter: list[int]) -> Any:
    """``env`` whose steps add to ``counter[0]`` (PGMORL's evaluation environment)."""
    step = env.step

    def counting(action: Any) -> Any:
        counter[0] += 1
        return step(action)

    env.step = counting
    return env


@dataclass(frozen=True)
class Conditioned:
    """CAPQL's policy for one weight: ``obs -> CAPQL.eval(obs, w)``."""

    agent: Any
    w: np.ndarray

    def __call__(self, obs: Any) -> np.ndarray:
        return self.agent.eval(np.asarray(obs, dtype=np.float32), self.w)


@dataclass(frozen=True)
class Member:
    """One PGMORL archive agent: ``obs -> MOPPO.eval(obs, w)`` (a sampled action)."""

    agent: Any

    def __call__(self, obs: Any) -> np.ndarray:
        return self.agent.eval(np.asarray(obs, dtype=np.float32), self.agent.np_weights)


@dataclass
class Trained:
    """What training left: the policies to score and what to record about them."""

    policies: list[Callable[[Any], Any]]
    config: dict[str, Any]
    extra: dict[str, Any]


def train_capql(req: Request, domain: GymDomain, meter: Meter) -> Trained:
    """CAPQL as MORL-Baselines' launcher runs it (``MORecordEpisodeStatistics`` around the
    environment, the constructor's defaults, ``gamma`` 0.99, ``log=False``); the environment
    and its action space seeded once from ``seed`` before ``train``."""
    import mo_gymnasium as mo_gym  # deferred: with the extra
    from mo_gymnasium.wrappers import MORecordEpisodeStatistics  # deferred: with the extra
    from morl_baselines.multi_policy.capql.capql import CAPQL  # deferred: the optional extra

    env = MORecordEpisodeStatistics(mo_gym.make(req.env_id), gamma=GAMMA)
    eval_env = mo_gym.make(req.env_id)  # train() wants one; with log=False it never steps it
    ref = np.asarray(domain.protocol_ref_point(GAMMA)[0] or np.zeros(domain.n_obj), dtype=float)
    kwargs = {"gamma": GAMMA, "log": False, "seed": req.seed, "device": "cpu"}
    try:
        agent = CAPQL(env, **kwargs)
        env.reset(seed=req.seed)  # train() resets unseeded: the environment's stream goes on
        env.action_space.seed(req.seed)  # the random actions before learning_starts
        env.step = meter.wrap(env.step)
        total = req.steps if req.steps is not None else UNBOUNDED
        meter.restart()
        try:
            agent.train(total_timesteps=total, eval_env=eval_env, ref_point=ref)
        except BudgetSpent:
            pass
        meter.stop("steps")
    finally:
        env.close()
        eval_env.close()
    W = equally_spaced_weights(domain.n_obj, req.front_weights)
    config = {"constructor": {**agent.get_config(), "log": False, "device": "cpu"},
              "train": {"total_timesteps": total, "ref_point": ref.tolist()},
              "front_weights": req.front_weights}  # fmt: skip
    extra = {"weights": W.tolist(), "global_step": int(agent.global_step),
             "episodes": int(agent.num_episodes),
             "policy": "CAPQL.eval(obs, w): the tanh of the mean action, one policy per weight"}  # fmt: skip
    return Trained([Conditioned(agent, w) for w in W], config, extra)


def train_pgmorl(req: Request, domain: GymDomain, meter: Meter) -> Trained:
    """PGMORL as MORL-Baselines' launcher runs it (``origin`` the reference point, the plain
    environment ``mo_gymnasium.make(env_id)`` to evaluate its population, the constructor's
    defaults, ``gamma`` 0.99, ``log=False``)."""
    import mo_gymnasium as mo_gym  # deferred: with the extra
    from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL  # deferred: the optional extra

    ref = np.asarray(domain.protocol_ref_point(GAMMA)[0], dtype=float)
    kwargs = {"origin": ref, "gamma": GAMMA, "log": False, "seed": req.seed, "device": "cpu"}
    total = req.steps if req.steps is not None else UNBOUNDED
    algo = PGMORL(env_id=req.env_id, **kwargs)
    eval_steps = [0]
    eval_env = _counted(mo_gym.make(req.env_id), eval_steps)
    try:
        eval_env.reset(seed=req.seed)  # the launcher leaves it unseeded: the archive would vary
        algo.env.step = meter.wrap(algo.env.step, algo.num_envs)  # the agents step this one
        meter.restart()
        try:
            algo.train(total_timesteps=total, eval_env=eval_env, ref_point=ref)
            meter.stop("algorithm")
        except BudgetSpent:  # PGMORL's own end-of-generation evaluation of its current agents
            meter.stop("steps")
            algo._PGMORL__eval_all_agents(
                eval_env=eval_env, evaluations_before_train=[np.zeros(algo.reward_dim)
                                                             for _ in algo.agents],
                ref_point=ref, add_to_prediction=False,
            )  # fmt: skip
    finally:
        algo.env.close()
        eval_env.close()
    members = list(algo.archive.individuals)
    config = {"constructor": {**algo.get_config(), "origin": ref.tolist(), "log": False,
                              "device": "cpu"},
              "train": {"total_timesteps": total, "ref_point": ref.tolist()}}  # fmt: skip
    extra = {
        "archive_evaluations": [np.asarray(e, dtype=float).tolist()
                                for e in algo.archive.evaluations],
        "archive_weights": [np.asarray(a.weights.cpu(), dtype=float).tolist() for a in members],
        "algorithm_eval_steps": int(eval_steps[0]),
        "global_step": int(algo.global_step),
        "policy": "MOPPO.eval(obs, w): a sampled action on the raw observation, as PGMORL "
                  "evaluates its population (torch seeded before the protocol)",
    }  # fmt: skip
    return Trained([Member(a) for a in members], config, extra)


TRAINERS = {"capql": train_capql, "pgmorl": train_pgmorl}


def _versions() -> dict[str, str]:
    import gymnasium
    import mo_gymnasium
    import morl_baselines
    import torch

    return {"mopg": mopg_version, "morl_baselines": morl_baselines.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "mo_gymnasium": mo_gymnasium.__version__, "numpy": np.__version__,
            "python": platform.python_version()}  # fmt: skip


@dataclass
class PeerRun:
    """A finished run: ``summary`` (``result.json``) and the policies that were scored."""

    summary: dict[str, Any]
    policies: list[Callable[[Any], Any]]


def run_peer(req: Request, domain: GymDomain) -> PeerRun:
    """Train ``req.algo`` on ``req.env_id`` with MORL-Baselines and score its final policies by
    :func:`~mopg.domains.gym.morl_protocol` on ``domain``'s environment and horizon (the same
    call as :func:`~mopg.domains.gym.morl_evaluate`, with MORL-Baselines' policies)."""
    import torch  # deferred: the optional extra
    from morl_baselines.common.evaluation import seed_everything  # deferred: the optional extra
    from threadpoolctl import threadpool_limits  # deferred: scikit-learn's, always there

    torch.set_num_threads(req.threads)
    with contextlib.suppress(RuntimeError):  # only before any inter-op work of this process
        torch.set_num_interop_threads(req.threads)
    quiet = open(os.devnull, "w") if not req.verbose else None
    try:
        with threadpool_limits(req.threads), warnings.catch_warnings():
            if quiet is not None:
                warnings.simplefilter("ignore")
            seed_everything(req.seed)
            meter = Meter(req.steps, req.wall)
            cpu0, t0 = time.process_time(), time.perf_counter()
            with contextlib.redirect_stdout(quiet) if quiet else contextlib.nullcontext():
                trained = TRAINERS[req.algo](req, domain, meter)
            train_wall, train_cpu = time.perf_counter() - t0, time.process_time() - cpu0
            ref, source = domain.protocol_ref_point(PROTOCOL_GAMMA)
            sum_ref, _ = domain.protocol_ref_point(None)
            torch.manual_seed(req.seed)  # PGMORL's policies sample their actions
            cpu1 = time.process_time()
            block = morl_protocol(trained.policies, domain.make_env, ref_point=ref,
                                  sum_ref_point=sum_ref, seed=req.seed, horizon=domain.horizon)  # fmt: skip
            eval_cpu = time.process_time() - cpu1
    finally:
        if quiet is not None:
            quiet.close()
    block["ref_point_source"] = source
    J = np.asarray(block["J"], dtype=float).reshape(-1, domain.n_obj)
    summary: dict[str, Any] = {
        "method": req.algo,
        "implementation": "morl-baselines",
        "env": req.env_id,
        "seed": req.seed,
        "budget": {"steps": req.steps, "wall_seconds": req.wall},
        "env_steps": meter.done,
        "stopped_by": meter.stopped_by,
        "train_wall_seconds": train_wall,
        "eval_wall_seconds": block["wall_seconds"],
        "train_cpu_seconds": train_cpu,
        "eval_cpu_seconds": eval_cpu,
        "train_loop_seconds": meter.seconds,
        "steps_per_second": meter.done / meter.seconds if meter.seconds > 0 else None,
        "threads": req.threads,
        "hypervolume": block["hypervolume"],
        "eum": block["eum"],
        "cardinality": block["cardinality"],
        "best_forward_return": best_forward_return(block),
        "front": J[block["nondominated"]].tolist(),
        "policies": len(trained.policies),
        "J": J.tolist(),
        "sum_J": block["sum"]["J"],
        "morl_eval": block,
        **trained.extra,
        # what mopg plot reads (mopg.experiments.rundirs.load_run)
        "domain": f"gym:{req.env_id}",
        "algorithm": req.algo,
        "setting": "morl-baselines",
        "config": {
            "domain": {"name": f"gym:{req.env_id}"},
            "algorithm": {"name": req.algo, **trained.config},
            "seed": req.seed,
            "threads": req.threads,
        },
        "versions": _versions(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    return PeerRun(summary, trained.policies)


def write_run(out: str | os.PathLike[str], summary: dict[str, Any]) -> Path:
    """``out/result.json`` and ``out/front.csv`` (every scored policy's discounted returns),
    written whole as ``mopg run`` writes its directories."""
    J = np.asarray(summary["J"], dtype=float)
    files = {"result.json": to_json(summary) + "\n",
             "front.csv": front_csv(J, np.zeros((len(J), 0)))}  # fmt: skip
    return write_directory_atomically(out, files, replaceable=replaceable_run_directory)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        req, domain = check_request(argv)
    except BadInput as exc:
        print(f"peers.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        run = run_peer(req, domain)
    except KeyboardInterrupt:
        print("peers.py: interrupted; nothing written", file=sys.stderr)
        return 130
    finally:
        domain.close()
    try:
        path = write_run(req.out, run.summary)
    except ValueError as exc:  # mopg.io.OutputError: the directory went away during the run
        print(f"peers.py: error: {exc}", file=sys.stderr)
        return 1
    s = run.summary
    print(f"{s['method']} on {s['env']} seed {s['seed']}: {s['env_steps']:,} steps in "
          f"{s['train_wall_seconds']:.1f} s ({s['stopped_by']}), HV {s['hypervolume']}, "
          f"EUM {s['eum']}, cardinality {s['cardinality']}, best forward return "
          f"{s['best_forward_return']}; evaluation {s['eval_wall_seconds']:.1f} s -> {path}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
