"""Fuzz tests of the ``mopg`` command line: hypothesis draws argv for every subcommand.

Every example runs ``mopg.cli.main(argv)`` in-process (``MOPG_DEBUG`` unset) in a fresh
directory of its own, also the working directory (so the default ``runs/`` lands there), and
checks the README's error contract (:func:`problems`):

- the exit status is 0 or 2 (never 1, never an uncaught exception);
- stderr holds no ``Traceback``;
- with exit status 2, stdout is empty and stderr is exactly one non-empty line
  ``mopg: error: ...``;
- with exit status 2, nothing was written: the example's directory (``--out`` included; a
  file or a directory already there unchanged) and the saved runs are as they were;
- ``bench``, ``reproduce`` and the top-level junk are refused (never a benchmark or a table);
- a ``run`` that exits 0 and prints ``-> DIR`` left ``DIR/result.json`` and ``DIR/front.csv``.

The keys and values come from ``mopg.experiments.configs.default_config`` (what
``mopg run DOMAIN ALGO --show-config`` prints), once at import, for the domains lqg2, lqg3, dam2,
dam3 and, when ``mo_gymnasium`` is importable, gym:water-reservoir-v0, and the algorithms ws,
sdp, limit, ra, pfa, fqi, mofqi and pmga in every setting (the unsupported pairs must be
refused). Each example is clean (defaults, choices, small valid numbers), mild (one mutated
pair) or wild: values of the wrong type, out of range, negative, zero, huge, empty, nan/inf,
malformed lists and dicts; unknown keys, ``section.key`` forms and the wrong section; stray
flags and options; bad ``--seed``, ``--setting``, ``--out``, ``--theta``, ``--t``,
``--episodes`` and ``--horizon``; JSON and TOML ``--config`` files.

Speed: the ``run`` examples that may do real work (:func:`run_executed`) are the LQG's ws, ra,
pfa and pmga, exact and sampled, with integers of at most 12 and tiny budgets appended after the
fuzzed pairs (:data:`BUDGETS`); every other ``run`` adds ``--show-config`` (validation only), so
huge budgets are only ever validated. ``evaluate`` takes at most 10 episodes and horizons that
are small or beyond any memory (refused up front). Inputs that break the contract in files
other than ``cli.py`` and ``params.py`` are reported to the lead, kept out of the strategies
and listed in :data:`REPORTED` (non-strict xfail).

Examples, all derandomised (``derandomize=True, database=None``): 830 in total, run
--show-config 300, run executed 110, evaluate 130, describe 40, query 50, evaluate RUN_DIR 25,
plot 25, reproduce 80, bench 30, top level 40.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import os
import re
import shutil
import tempfile
import types
import typing
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mopg.cli import main
from mopg.domains import domain_class
from mopg.experiments.configs import config_class, default_config, domain_option_types

HAVE_GYM = importlib.util.find_spec("mo_gymnasium") is not None
GYM = "gym:water-reservoir-v0"
DOMAINS = ("lqg2", "lqg3", "dam2", "dam3", *((GYM,) if HAVE_GYM else ()))
ALGORITHMS = ("ws", "sdp", "limit", "ra", "pfa", "fqi", "mofqi", "pmga")
SETTINGS = (None, "exact", "sampled")


def fuzz(n: int) -> Any:
    """The settings of every test here: ``n`` examples, never flaky, no deadline."""
    return settings(
        max_examples=n,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
    )


# ------------------------------------------------------------------------------ the keys
@dataclass(frozen=True, eq=False)  # hashed by identity: defaults may be lists
class Field:
    section: str  # "domain" or "algorithm"
    key: str
    default: Any
    tp: Any = Any  # the annotation: choices of a Literal, integers

    @property
    def arms(self) -> tuple[Any, ...]:
        if typing.get_origin(self.tp) in (Union, types.UnionType):
            return typing.get_args(self.tp)
        return (self.tp,)

    @property
    def choices(self) -> tuple[Any, ...]:
        return tuple(
            c for a in self.arms if typing.get_origin(a) is Literal for c in typing.get_args(a)
        )

    @property
    def integer(self) -> bool:
        return int in self.arms or type(self.default) is int


def _fields(config: dict[str, Any]) -> tuple[Field, ...]:
    """The keys of a ``--show-config`` mapping, with their defaults and annotations."""
    cls = domain_class(config["domain"]["name"])
    dom = domain_option_types(cls)
    alg = config_class(cls, config["algorithm"]["name"], config["setting"]).field_types()
    return (
        *(Field("domain", k, v, dom.get(k, Any)) for k, v in config["domain"].items()
          if k != "name"),
        *(Field("algorithm", k, v, alg.get(k, Any)) for k, v in config["algorithm"].items()
          if k != "name"),
    )  # fmt: skip


def _collect() -> tuple[dict, dict, dict]:
    """``default_config`` of every (domain, algorithm, setting) once (``None``: refused)."""
    configs: dict[tuple[str, str, str | None], dict | None] = {}
    for key in ((d, a, s) for d in DOMAINS for a in ALGORITHMS for s in SETTINGS):
        try:
            configs[key] = default_config(*key)
        except ValueError:
            configs[key] = None
    by_alg: dict[str, dict[str, Field]] = {a: {} for a in ALGORITHMS}
    by_dom: dict[str, dict[str, Field]] = {d: {} for d in DOMAINS}
    for (d, a, _), cfg in configs.items():
        for f in _fields(cfg) if cfg is not None else ():
            (by_dom[d] if f.section == "domain" else by_alg[a]).setdefault(f.key, f)
    return configs, by_alg, by_dom


CONFIGS, ALG_FIELDS, DOM_FIELDS = _collect()


@functools.cache
def fields_of(domain: str, algorithm: str, setting: str | None) -> tuple[Field, ...]:
    """The keys of a run: its ``--show-config`` keys, else (a refused pair, a junk setting) the
    algorithm's keys on other domains and the domain's keys."""
    cfg = CONFIGS.get((domain, algorithm, setting))
    if cfg is not None:
        return _fields(cfg)
    return (*DOM_FIELDS.get(domain, {}).values(), *ALG_FIELDS.get(algorithm, {}).values())


# ------------------------------------------------------------------------------ the values
# fmt: off
JUNK = [
    "", " ", "abc", "nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "null", "none",
    "true", "false", "yes", "off", "[]", "[[]]", "{}", '{"a": 1}', "[1,", "1,,2", ",", "1;2",
    "0x10", "1_0", "1e3", "-1", "0", "-0", "1", "2", "1.5", "-2.5", "1e308", "-1e308", "5e-324",
    "1e-300", "1000000000000", "9" * 30, "-" + "9" * 30, "a\nb", "'1'", '"1"', "１２", "[nan]",
    "[1e999]", '["a"]', "[true]", "[1, 2, 3, 4, 5, 6, 7, 8, 9, 10]", "[[1, 2], [3]]",
]
#: ``env_kwargs`` of the gym reservoir (the ones of :data:`REPORTED` left out).
DICTS = ['{}', '{"foo": 1}', '{"nO": 3}', '{"nO": "x"}', '{"penalize": true}',
         '{"time_limit": 10}', '{"time_limit": 200}', '{"normalized_action": true}',
         '{"initial_state": "x"}']
JUNK_KEYS = ["seed", "setting", "name", "algorithm.name", "domain.name", "nosuch", "",
             "algorithm.nosuch", "domain.nosuch", "seed.x", "algorithm", "domain", "="]
JUNK_DOMAINS = ["lqg1", "lqg99999999999999999999", "LQG2", "dam9", "gym:", "gym:nope-v0", "",
                "lqg２", "lqg02"]
JUNK_ALGORITHMS = ["", "RA", "nosuch", "ws ", "pmga2"]
SEEDS = ["0", "1", "7", "-1", "x", "", "1.5", "1e3", "1_0", "9" * 20, "+3", " 4 ", "０", "-0"]
BAD_SETTINGS = ["", "EXACT", "bogus", "exact ", "sampled,exact"]
STRAYS = [["--bogus"], ["-x"], ["extra"], ["--set"], ["--seed"], ["--out"], ["--setting"],
          ["--config"], ["--show-config=1"], ["--"], ["-"], ["--theta", "1"], ["--t", "0.5"],
          ["--t"], ["--exact"], ["--episodes", "3"], ["--se", "1"], ["--show"], ["-h"],
          ["--config", "@DIR@/missing.json"], ["--config", "@DIR@/afile"],
          ["--config", "@DIR@/empty"]]
#: ``--out`` of a run: fresh, nested, a file, below a file, a directory holding something
#: else, an empty directory, empty, the example's directory itself, or none (``runs/...``).
OUTS = ["@DIR@/out", "@DIR@/a/b/out", "@DIR@/afile", "@DIR@/afile/out", "@DIR@/foreign",
        "@DIR@/empty", "", "@DIR@/.", None]
CLEAN_OUTS = ["@DIR@/out", "@DIR@/a/b/out", "@DIR@/empty", None]
# fmt: on


def _text(v: Any) -> str:
    """A value as ``--set`` takes it: strings as written, the rest as JSON."""
    return v if isinstance(v, str) else json.dumps(v)


def _as_int(text: str) -> int | None:
    try:
        return int(text.strip())
    except ValueError:
        return None


def _cap(texts: list[str], f: Field, int_cap: int | None) -> list[str]:
    """With ``int_cap``, an integer key takes no integer larger than it (but its default)."""
    if int_cap is not None and f.integer:
        texts = [
            t
            for t in texts
            if (n := _as_int(t)) is None or abs(n) <= int_cap or t == _text(f.default)
        ]
    return list(dict.fromkeys(texts))


@functools.cache
def clean_texts(f: Field, int_cap: int | None = None) -> list[str]:
    """Values that are likely valid: the default, the choices, small changes."""
    v = f.default
    out = [_text(v), *map(_text, f.choices)]
    if isinstance(v, bool):
        out += ["true", "false"]
    elif isinstance(v, int):
        out += [str(max(v, 1)), "1", "2", "3"]
    elif isinstance(v, float):
        out += [_text(v * 0.5), _text(v * 0.9 if v else 0.1)]
    elif isinstance(v, list) and v:
        out.append(",".join(map(_text, v)))
    return _cap(out, f, int_cap)


@functools.cache
def value_texts(f: Field, int_cap: int | None = None) -> list[str]:
    """Mutations of ``f``'s default as ``--set`` texts (see :func:`_cap` for ``int_cap``)."""
    v = f.default
    out = [*clean_texts(f), *JUNK]
    if isinstance(v, bool):
        out += ["TRUE", "tru", "2", "on", "no"]
    elif isinstance(v, (int, float)):
        out += [_text(x) for x in (-v, 0, v * 10, v / 10, v + 1, v * 1e6, float(v), -1e-9)]
    elif isinstance(v, list):
        flat = ",".join(map(_text, v))
        out += [_text(v[:-1]), _text([*v, *v[:1]]), _text([v]), flat + ",", "[" + flat,
                _text(["x"] * len(v)), "[" + ",".join(["NaN"] * max(1, len(v))) + "]"]  # fmt: skip
    elif v is None:
        out += ["[0, 0]", "[-0.5, -0.5]", "[[0, 0], [0, 0]]", "0.5", "1", "3", "x"]
    out += [t for c in f.choices if isinstance(c, str) for t in (c.upper(), c + "_", " " + c)]
    if f.key in ("env_kwargs", "learning_env_kwargs"):
        out = [t for t in out if not t.lstrip().startswith("{")] + DICTS
    return _cap(out, f, int_cap)


def key_forms(f: Field) -> list[str]:
    other = "algorithm" if f.section == "domain" else "domain"
    return [f"{f.section}.{f.key}", f"{other}.{f.key}", f"{f.section}.{f.key}.x", f".{f.key}",
            f"{f.key}.", f" {f.key} ", f.key.upper(), f"{f.section}."]  # fmt: skip


@st.composite
def set_item(draw: Any, fields: Sequence[Field], wild: bool, int_cap: int | None = None) -> str:
    """One ``--set`` item: ``key=value`` of a real key (clean), or mutated keys, values, forms."""
    if not wild:
        f = draw(st.sampled_from(fields))
        key = f.key if draw(st.integers(0, 3)) else f"{f.section}.{f.key}"
        return f"{key}={draw(st.sampled_from(clean_texts(f, int_cap)))}"
    if fields and draw(st.integers(0, 9)) < 8:
        f = draw(st.sampled_from(fields))
        key = f.key if draw(st.booleans()) else draw(st.sampled_from(key_forms(f)))
        value = draw(st.sampled_from(value_texts(f, int_cap)))
    else:
        key = draw(st.sampled_from(JUNK_KEYS))
        value = draw(st.sampled_from(["1", "0", "x", "", "true", "nan", "-1"]))
    form = draw(st.integers(0, 19))
    return {0: key, 1: f"={value}", 2: f"{key}=={value}", 3: f"{key}={value}={value}",
            4: f" {key} = {value} "}.get(form, f"{key}={value}")  # fmt: skip


@st.composite
def set_units(draw: Any, fields: Sequence[Field], level: int, int_cap: int | None = None):
    """``--set`` options: clean pairs at level 0, one mutated pair at 1, any number at 2."""
    if not fields and level < 2:
        return []
    if level < 2:
        items = draw(st.lists(set_item(fields, wild=False, int_cap=int_cap), max_size=3))
        if level == 1:
            items.insert(draw(st.integers(0, len(items))),
                         draw(set_item(fields, wild=True, int_cap=int_cap)))  # fmt: skip
        return [["--set", *items]] if items else []
    return [["--set", *draw(st.lists(set_item(fields, wild=True, int_cap=int_cap),
                                     min_size=1, max_size=4))]
            for _ in range(draw(st.integers(0, 3)))]  # fmt: skip


@dataclass
class Case:
    """An argv with placeholders (``@DIR@`` the example's directory, ``@RUN:name@`` a saved
    run), a config file to write first (name, text) and what must happen (``refused``)."""

    argv: list[str]
    config_file: tuple[str, str] | None = None
    notes: dict[str, Any] = field(default_factory=dict)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v != v:
        return "nan"
    if isinstance(v, float) and abs(v) == float("inf"):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(data: dict[str, Any]) -> str:
    """A small TOML writer: the top-level values, then a table per section (``None`` left out,
    TOML has none)."""
    lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and v is not None]  # fmt: skip
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            lines += [f"{json.dumps(s)} = {_toml_value(x)}" for s, x in v.items() if x is not None]
    return "\n".join(lines) + "\n"


# fmt: off
TYPED_JUNK = [None, True, "x", "", 0, -1, 1.5, 10**12, 10**30, float("nan"), float("inf"), [],
              [1, 2], [[1]], {"a": 1}, "nan", -1e308]
# fmt: on


@st.composite
def config_file(draw: Any, fields: Sequence[Field], domain: str, algorithm: str):
    """A JSON or TOML file in the layout of ``--show-config``, with mutated typed values."""
    data: dict[str, Any] = {}
    for _ in range(draw(st.integers(0, 4))):
        if fields and draw(st.integers(0, 4)):
            f = draw(st.sampled_from(fields))
            if not isinstance(data.get(f.section), dict):
                data[f.section] = {}
            data[f.section][f.key] = draw(st.sampled_from([f.default, *TYPED_JUNK]))
        else:
            key = draw(st.sampled_from(["seed", "setting", "domain", "algorithm", "nosuch"]))
            data[key] = draw(st.sampled_from([0, 3, -1, "exact", "sampled", "x", {}, [], None,
                                              {"name": domain}, {"name": algorithm},
                                              {"name": "lqg9"}, {"name": "ws"}]))  # fmt: skip
    if draw(st.booleans()):
        return "cfg.json", json.dumps(data)
    return "cfg.toml", to_toml(data) if draw(st.integers(0, 9)) else "[algorithm\n"


def _arrange(draw: Any, head: list[str], units: list[list[str]]) -> list[str]:
    """``head`` then the option units in a drawn order."""
    return head + [tok for unit in draw(st.permutations([u for u in units if u])) for tok in unit]


# ------------------------------------------------------------------------------ run
@st.composite
def run_show_config(draw: Any) -> Case:
    """``mopg run DOMAIN ALGO ... --show-config``: every pair and setting, values unbounded."""
    level = draw(st.sampled_from([0, 1, 2, 2]))
    domain = draw(st.sampled_from(DOMAINS if draw(st.integers(0, 19)) else JUNK_DOMAINS))
    algorithm = draw(st.sampled_from(ALGORITHMS if draw(st.integers(0, 19)) else JUNK_ALGORITHMS))
    setting = draw(st.sampled_from(SETTINGS if level < 2 or draw(st.integers(0, 9))
                                   else BAD_SETTINGS))  # fmt: skip
    fields = fields_of(domain, algorithm, setting)
    units: list[list[str]] = [["--show-config"], *draw(set_units(fields, level))]
    if setting is not None:
        units.append(["--setting", setting] if draw(st.booleans()) else [f"--setting={setting}"])
    if draw(st.booleans()):
        units.append(["--seed", draw(st.sampled_from(SEEDS[:3] if level < 2 else SEEDS))])
    if level == 2 and draw(st.integers(0, 3)) == 0:
        units.append(draw(st.sampled_from(STRAYS)))
    out = draw(st.sampled_from(OUTS))
    if out is not None:
        units.append(["--out", out])
    cfg = None
    if draw(st.integers(0, 4)) == 0:
        cfg = draw(config_file(fields, domain, algorithm))
        units.append(["--config", f"@DIR@/{cfg[0]}"])
    return Case(_arrange(draw, ["run", domain, algorithm], units), config_file=cfg)


#: Tiny budgets appended after the fuzzed ``--set`` pairs of a run that executes.
BUDGETS = {
    ("ws", "exact"): ["divisions=3"],
    ("ra", "exact"): ["directions=2", "max_iter=3"],
    ("pfa", "exact"): ["max_opt_iter=3", "max_corr_iter=2", "max_points=4", "divisions=2"],
    ("pmga", "exact"): ["iterations=2"],
    ("ra", "sampled"): ["directions=2", "max_iter=2", "episodes=100", "algorithm.horizon=20"],
    ("pfa", "sampled"): ["max_opt_iter=3", "max_corr_iter=2", "max_points=4", "divisions=2",
                         "episodes=100", "algorithm.horizon=20"],
    ("pmga", "sampled"): ["iterations=2", "episodes=5", "algorithm.horizon=5"],
}  # fmt: skip


_PGPE = re.compile(r"\s*(algorithm\.)?exploration\s*=\s*parameter\s*")


@st.composite
def run_executed(draw: Any) -> Case:
    """``mopg run lqgQ ALGO ...`` that may really run: integers of at most 12, budgets last."""
    level = draw(st.sampled_from([0, 0, 1, 2]))
    domain = draw(st.sampled_from(["lqg2", "lqg3"]))
    algorithm, setting = draw(st.sampled_from(sorted(BUDGETS)))
    fields = fields_of(domain, algorithm, setting)
    units = draw(set_units(fields, level, int_cap=12))
    other = "sampled" if setting == "exact" else "exact"
    chosen = draw(
        st.sampled_from([setting, None] if level < 2 else [setting, other, *BAD_SETTINGS])
    )
    if chosen is None and setting == "sampled":
        chosen = setting
    if chosen is not None:
        units.append(["--setting", chosen])
    if draw(st.booleans()):
        units.append(["--seed", draw(st.sampled_from(SEEDS[:3] if level < 2 else SEEDS))])
    if level == 2 and draw(st.integers(0, 2)) == 0:
        units.append(draw(st.sampled_from(STRAYS)))
    out = draw(st.sampled_from(CLEAN_OUTS if level < 2 else OUTS))
    if out is not None:
        units.append(["--out", out])
    argv = _arrange(draw, ["run", domain, algorithm], units)
    if chosen in (None, "exact"):  # REPORTED["pgpe-exact"]
        argv = [t for t in argv if not _PGPE.fullmatch(t)]
    return Case([*argv, "--set", *BUDGETS[(algorithm, setting)]])


# ------------------------------------------------------------------------------ evaluate
#: Each domain's theta: its valid lengths and the first one's values.
THETAS = {"lqg2": ([2, 4], [-0.5, -0.5]), "lqg3": ([3, 9], [-0.5, -0.5, -0.5]),
          "dam2": ([5], [50, 0, 0, 0, 0]), "dam3": ([5], [50, 0, 0, 0, 0]),
          GYM: ([2], [50, 0])}  # fmt: skip
# fmt: off
THETA_JUNK = ["nan", "inf", "-inf", "1e308", "-1e308", "abc", "", "1", "-2.2", "0x1", "1e999",
              "5e-324", " -0.5 ", "1.05", "-0.0"]
EVAL_JUNK_DOMAINS = ["lqg1", "lqg0", "lqg", "LQG2", "lqg2 ", "lqg-2", "lqg02", "lqg２", "lqg1000",
                     "dam1", "dam9", "dam", "gym:", "gym:nope-v0", "", "nosuch", "@DIR@/afile",
                     "@DIR@/empty", "@DIR@/foreign"]
EPISODES = ["2", "3", "10", "1", "0", "-1", "x", "1.5", "", "1e3", "1_0", "1000000000000", "9" * 30]
HORIZONS = ["1", "2", "5", "20", "0", "-1", "x", "", "1000000000000", "9" * 30]
# fmt: on


@st.composite
def theta_text(draw: Any, domain: str, wild: bool) -> str:
    lengths, base = THETAS.get(domain, ([2], [-0.5, -0.5]))
    n = draw(
        st.sampled_from(lengths) if not wild or draw(st.integers(0, 4)) else st.integers(0, 10)
    )
    q = len(base)
    if n == q:
        values = list(base)
    elif n == q * q and domain.startswith("lqg"):  # the full gain -0.5 I, column-major
        values = [-0.5 if i % (q + 1) == 0 else 0.0 for i in range(n)]
    else:
        values = [base[0]] * n
    texts = [_text(v) for v in values]
    for i in range(len(texts)):
        roll = draw(st.integers(0, 29 if wild else 200))
        if roll == 0:
            texts[i] = draw(st.sampled_from(THETA_JUNK))
        elif roll < 3:
            texts[i] = _text(float(values[i]) + draw(st.sampled_from([0.1, -0.1, 0.6, -2.5])))
    sep = draw(st.sampled_from([",", ",", ", ", ";", ",,"] if wild else [",", ", "]))
    return sep.join(texts)


@st.composite
def domain_sets(draw: Any, domain: str, level: int, int_cap: int) -> list[list[str]]:
    """Domain options (``--set`` of evaluate and describe): integers (the domain's horizon) at
    most ``int_cap`` or beyond any memory (refused up front)."""
    units = draw(set_units(tuple(DOM_FIELDS.get(domain, {}).values()), level))
    keep = [[u[0], *(item for item in u[1:]
                     if (n := _as_int(item.partition("=")[2])) is None or abs(n) <= int_cap
                     or abs(n) >= 10**12)]
            for u in units]  # fmt: skip
    return [u for u in keep if len(u) > 1]


@st.composite
def evaluate_args(draw: Any) -> Case:
    """``mopg evaluate DOMAIN --theta ... (--exact | --episodes N) ...``."""
    level = draw(st.sampled_from([0, 1, 2, 2]))
    wild = level == 2
    domain = draw(st.sampled_from(DOMAINS if not wild or draw(st.integers(0, 9))
                                  else EVAL_JUNK_DOMAINS))  # fmt: skip
    units: list[list[str]] = []
    form = draw(st.integers(0, 9 if wild else 7))
    if form < 8:
        text = draw(theta_text(domain, wild))
        units.append(["--theta", text] if form < 5 else [f"--theta={text}"])
    elif form == 8:
        units.append(["--theta"])
    exact = (wild or domain.startswith("lqg")) and draw(st.booleans())  # closed forms: LQG
    mode = draw(st.integers(0, 9 if wild else 7))
    if mode < 8:
        units.append(["--exact"] if exact else
                     ["--episodes", draw(st.sampled_from(EPISODES if wild else EPISODES[:3]))])  # fmt: skip
    elif mode == 8:
        units += [["--exact"], ["--episodes", "3"]]
    if draw(st.booleans()):
        units.append(["--seed", draw(st.sampled_from(SEEDS if wild else SEEDS[:3]))])
    if draw(st.integers(0, 3)) == 0:
        units.append(["--horizon", draw(st.sampled_from(HORIZONS if wild else HORIZONS[:4]))])
    if draw(st.integers(0, 3)) == 0:
        units.append(["--grad"])
    if (domain == GYM or wild) and draw(st.integers(0, 2)) == 0:
        units.append(["--deterministic"])
    units += draw(domain_sets(domain, level, int_cap=1000))
    if wild and draw(st.integers(0, 4)) == 0:
        units.append(draw(st.sampled_from(STRAYS[:19])))
    return Case(_arrange(draw, ["evaluate", domain], units))


@st.composite
def describe_args(draw: Any) -> Case:
    level = draw(st.sampled_from([0, 1, 2]))
    domain = draw(st.sampled_from(DOMAINS if level < 2 or draw(st.integers(0, 3))
                                  else [*EVAL_JUNK_DOMAINS, "lqg99999999999999999999"]))  # fmt: skip
    units = draw(domain_sets(domain, level, int_cap=10**6))
    if level == 2 and draw(st.integers(0, 3)) == 0:
        units.append(draw(st.sampled_from(STRAYS[:19])))
    return Case(_arrange(draw, ["describe", domain], units))


# ------------------------------------------------------------------------------ saved runs
SAVED = {
    "ws2": ["run", "lqg2", "ws", "--set", "divisions=3"],
    "pmga2": ["run", "lqg2", "pmga", "--set", "iterations=2"],
    "pmga3": ["run", "lqg3", "pmga", "--set", "iterations=2"],
}
if HAVE_GYM:
    SAVED["gymra"] = ["run", GYM, "ra", "--set", "directions=1", "max_iter=1", "episodes=2",
                      "eval_episodes=2"]  # fmt: skip
RUN_DIRS = [f"@RUN:{name}@" for name in SAVED]
NOT_RUNS = ["@DIR@/nope", "@DIR@/afile", "@DIR@/empty", "@DIR@/foreign", ""]
# fmt: off
TS = ["0", "0.25", "0.5", "1", "1.0000001", "-0.1", "2", "nan", "inf", "", "a", "0.5,0.5",
      "0.2,0.3", "0.6,0.6", "-0,1", "1e-320", " 0.5 ", "0.5,", "0.1,0.1,0.1", "1e999"]
# fmt: on


#: Points of the generative space of the saved PMGA fronts.
CLEAN_TS = {
    "pmga2": ["0", "0.25", "0.5", "1", " 0.75 "],
    "pmga3": ["0,0", "0.2,0.3", "0.5,0.5", "0,1"],
}


@st.composite
def query_args(draw: Any) -> Case:
    """``mopg query DIR --t T ...`` on the saved PMGA fronts and on directories that are not."""
    if draw(st.booleans()):  # clean: points of the front's own space
        name = draw(st.sampled_from(sorted(CLEAN_TS)))
        ts = draw(st.lists(st.sampled_from(CLEAN_TS[name]), min_size=1, max_size=3))
        units = [draw(st.sampled_from([["--t", t], [f"--t={t}"]])) for t in ts]
        if draw(st.booleans()):
            units.append(["--episodes", draw(st.sampled_from(EPISODES[:3]))])
        return Case(_arrange(draw, ["query", f"@RUN:{name}@"], units))
    run = draw(st.sampled_from(RUN_DIRS if draw(st.integers(0, 4)) else NOT_RUNS))
    units = []
    for _ in range(draw(st.integers(0, 4))):
        t = draw(st.sampled_from(TS))
        units.append(draw(st.sampled_from([["--t", t], [f"--t={t}"], ["--t"]])))
    if draw(st.integers(0, 3)) == 0:
        units.append(["--episodes", draw(st.sampled_from(EPISODES))])
    if draw(st.integers(0, 5)) == 0:
        units.append(draw(st.sampled_from(STRAYS[:19])))
    return Case(_arrange(draw, ["query", run], units))


@st.composite
def evaluate_run_args(draw: Any) -> Case:
    """``mopg evaluate RUN_DIR ...`` on the saved runs: at most 10 episodes (REPORTED)."""
    if HAVE_GYM and draw(st.booleans()):  # clean: the gym run again, a few episodes
        units = [["--episodes", draw(st.sampled_from(EPISODES[:3]))], ["--seed", "3"],
                 ["--deterministic"]][: draw(st.integers(0, 3))]  # fmt: skip
        return Case(_arrange(draw, ["evaluate", "@RUN:gymra@"], units))
    units: list[list[str]] = []
    if draw(st.booleans()):
        units.append(["--episodes", draw(st.sampled_from(EPISODES[:10]))])
    if draw(st.booleans()):
        units.append(["--seed", draw(st.sampled_from(SEEDS))])
    for opt in (["--deterministic"], ["--exact"], ["--grad"], ["--theta", "-0.5,-0.5"],
                ["--horizon", "5"], ["--set", "gamma=0.5"]):  # fmt: skip
        if draw(st.integers(0, 5)) == 0:
            units.append(opt)
    return Case(_arrange(draw, ["evaluate", draw(st.sampled_from(RUN_DIRS))], units))


# fmt: off
PLOT_OUTS = ["@DIR@/f.png", "@DIR@/f.svg", "@DIR@/f.pdf", "@DIR@/f.txt", "@DIR@/f", "",
             "@DIR@/empty", "@DIR@/nodir/f.png", "@DIR@/afile/f.png", "@DIR@/afile", None]
# fmt: on


@st.composite
def plot_args(draw: Any) -> Case:
    if draw(st.integers(0, 2)) == 0:  # clean: fronts of one q, a new image
        dirs = draw(st.sampled_from([["@RUN:ws2@"], ["@RUN:pmga2@", "@RUN:ws2@"], ["@RUN:pmga3@"]]))
        units = [["--out", draw(st.sampled_from(PLOT_OUTS[:3]))]]
        return Case(
            _arrange(draw, ["plot", *dirs], [*units, ["--reference"]][: draw(st.integers(1, 2))])
        )
    pool = RUN_DIRS if draw(st.integers(0, 2)) else [*RUN_DIRS, *NOT_RUNS]
    dirs = draw(st.lists(st.sampled_from(pool), max_size=3))
    units = []
    if draw(st.booleans()):
        units.append(["--reference"])
    out = draw(st.sampled_from(PLOT_OUTS))
    if out is not None:
        units.append(["--out", out])
    if draw(st.integers(0, 5)) == 0:
        units.append(draw(st.sampled_from([["--bogus"], ["--reference=1"], ["--out"], ["-x"]])))
    return Case(_arrange(draw, ["plot", *dirs], units))


# ------------------------------------------------------------------------------ refused at once
# fmt: off
#: ``reproduce`` options refused before any work (by argparse, or --address without Ray): a
#: ``reproduce`` example holds one of them or an unknown table, so none ever runs a table.
REPRODUCE_POISON = [["--workers", "0"], ["--workers", "-1"], ["--workers", "x"], ["--seeds", "0"],
                    ["--seeds", "-2"], ["--seeds", "1.5"], ["--backend", "bogus"],
                    ["--backend", "RAY"], ["--out", ""], ["--bogus"], ["--quiet=1"],
                    ["--address", "auto"], ["--address", "127.0.0.1:6379"], ["--workers"],
                    ["--only"], ["-x"]]
REPRODUCE_OPTIONS = [["--workers", "1"], ["--workers", "2"], ["--seeds", "1"], ["--quiet"],
                     ["--backend", "local"], ["--out", "@DIR@/r"], ["--out", "@DIR@/afile"],
                     ["--out", "@DIR@/afile/r"], ["--out", "@DIR@/foreign"],
                     ["--only", "zzz-no-cell"], ["--only", "RA ex.", "zzz"], ["--only", ""],
                     ["--workers", "9" * 20]]
TABLES = ["table1", "table2", "table3", "figures"]
BAD_TABLES = ["table4", "table0", "TABLE1", "", "figure", "figures2", "table1 ", "-"]
BENCH_POISON = [["--bogus"], ["--quick=1"], ["--json=yes"], ["extra"], ["-x"], ["--quick", "1"],
                ["--", "x"], ["--jsonx"], ["--set", "a=1"]]
TOP = ["", "runn", "RUN", "Run", "evaluat", "bench2", "reproduce?", "help", "-x", "--bogus",
       "-", "--version", "--help", "-h", "--versio", "plots", "query=1", "describe "]
TOP_REST = ["lqg2", "ws", "--show-config", "--set", "x=1", "-0.5", "--theta", "--t", "0.5",
            "run", "bench"]
# fmt: on


@st.composite
def reproduce_args(draw: Any) -> Case:
    bad_table = draw(st.integers(0, 3)) == 0
    table = draw(st.sampled_from(BAD_TABLES if bad_table else TABLES))
    units = draw(st.lists(st.sampled_from(REPRODUCE_OPTIONS), max_size=3))
    if not bad_table or draw(st.booleans()):
        units += draw(st.lists(st.sampled_from(REPRODUCE_POISON), min_size=1, max_size=2))
    return Case(_arrange(draw, ["reproduce", table], units), notes={"refused": True})


@st.composite
def bench_args(draw: Any) -> Case:
    units = draw(st.lists(st.sampled_from([["--quick"], ["--json"]]), max_size=2))
    units += draw(st.lists(st.sampled_from(BENCH_POISON), min_size=1, max_size=2))
    return Case(_arrange(draw, ["bench"], units), notes={"refused": True})


@st.composite
def top_level_args(draw: Any) -> Case:
    """No subcommand, an unknown one, or top-level flags (``--help``/``--version`` exit 0)."""
    argv = [draw(st.sampled_from(TOP)), *draw(st.lists(st.sampled_from(TOP_REST), max_size=4))]
    if draw(st.integers(0, 9)) == 0:
        argv = []
    exits = any(t == "-h" or t.startswith(("--h", "--v")) for t in argv)  # argparse's exit 0
    return Case(argv, notes={"refused": not exits})


# ------------------------------------------------------------------------------ the contract
def _expand(token: str, root: Path, runs: dict[str, Path]) -> str:
    token = token.replace("@DIR@", str(root))
    return re.sub(r"@RUN:(\w+)@", lambda m: str(runs[m.group(1)]), token)


def snapshot(*roots: Path) -> dict[str, Any]:
    """Every path under ``roots``: ``"dir"``, or a file's size and modification time."""
    seen: dict[str, Any] = {}
    for root in roots:
        for p in root.rglob("*"):
            s = p.lstat()
            seen[str(p)] = "dir" if p.is_dir() else (s.st_size, s.st_mtime_ns)
    return seen


@contextlib.contextmanager
def example_dir(base: Path) -> Iterator[Path]:
    """A fresh directory, also the working directory, holding a file, a directory with
    something that is not a run, and an empty directory."""
    root = Path(tempfile.mkdtemp(dir=base))
    (root / "afile").write_text("not a directory\n")
    (root / "foreign").mkdir()
    (root / "foreign" / "notes.txt").write_text("mine\n")
    (root / "empty").mkdir()
    cwd = os.getcwd()
    os.chdir(root)
    try:
        yield root
    finally:
        os.chdir(cwd)
        shutil.rmtree(root, ignore_errors=True)


def call(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    """``mopg argv`` in-process: ``(exit status, stdout, stderr)``; argparse's own exit
    (``--help``, ``--version``) gives its status."""
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out, err = capsys.readouterr()
    return rc, out, err


def problems(
    case: Case, argv: list[str], rc: int, out: str, err: str, before: dict, after: dict
) -> list[str]:
    """What breaks the README's contract in one call (nothing: ``[]``)."""
    found = []
    if rc not in (0, 2):
        found.append(f"exit status {rc}")
    if "Traceback" in err:
        found.append("a traceback on stderr")
    if rc == 2:
        line, _, rest = err.partition("\n")
        message = line.removeprefix("mopg: error: ")
        if not (line.startswith("mopg: error: ") and message.strip() and rest == ""):
            found.append(f"not one line 'mopg: error: ...' on stderr: {err!r}")
        if out:
            found.append(f"stdout not empty: {out[:200]!r}")
        if before != after:
            new = sorted(set(after) - set(before))
            changed = sorted(k for k in before if after.get(k) != before[k])
            found.append(f"written on disk: new {new[:5]}, changed or gone {changed[:5]}")
    if rc == 0 and case.notes.get("refused"):
        found.append("accepted, but it must be refused before any work")
    m = re.search(r" -> (.+)$", out.strip()) if rc == 0 and argv[:1] == ["run"] else None
    if m and not all((Path(m.group(1)) / n).is_file() for n in ("result.json", "front.csv")):
        found.append(f"{m.group(1)} lacks result.json or front.csv")
    return found


@dataclass
class Outcome:
    argv: list[str]
    rc: int
    out: str
    err: str
    problems: list[str]


def run_case(
    case: Case, capsys: pytest.CaptureFixture[str], base: Path, runs: dict[str, Path]
) -> Outcome:
    """Run ``case`` in a fresh example directory and check it against the contract."""
    with example_dir(base) as root:
        argv = [_expand(t, root, runs) for t in case.argv]
        if case.config_file is not None:
            (root / case.config_file[0]).write_text(case.config_file[1], encoding="utf-8")
        before = snapshot(root, *runs.values())
        rc, out, err = call(capsys, argv)
        after = snapshot(root, *runs.values())
        return Outcome(argv, rc, out, err, problems(case, argv, rc, out, err, before, after))


def check(case: Case, capsys: pytest.CaptureFixture[str], base: Path, runs: dict[str, Path]):
    o = run_case(case, capsys, base, runs)
    assert not o.problems, f"mopg {o.argv!r}: {'; '.join(o.problems)}\nstderr: {o.err}"


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MOPG_DEBUG", raising=False)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)


@pytest.fixture(scope="module")
def saved_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Small runs to query, plot and evaluate again."""
    root = tmp_path_factory.mktemp("saved")
    for name, argv in SAVED.items():
        assert main([*argv, "--out", str(root / name)]) == 0, name
    return {name: root / name for name in SAVED}


@pytest.fixture
def base(tmp_path: Path) -> Path:
    return tmp_path


# ------------------------------------------------------------------------------ the tests
@fuzz(300)
@given(case=run_show_config())
def test_run_show_config(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(110)
@given(case=run_executed())
def test_run_executes(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(130)
@given(case=evaluate_args())
def test_evaluate(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(40)
@given(case=describe_args())
def test_describe(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(50)
@given(case=query_args())
def test_query(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(25)
@given(case=evaluate_run_args())
def test_evaluate_run_dir(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(25)
@given(case=plot_args())
def test_plot(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(80)
@given(case=reproduce_args())
def test_reproduce_refused(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(30)
@given(case=bench_args())
def test_bench_refused(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


@fuzz(40)
@given(case=top_level_args())
def test_top_level(case, capsys, base, saved_runs):
    check(case, capsys, base, saved_runs)


def test_query_t_nan_names_t(capsys, base, saved_runs):
    for run in ("@RUN:pmga2@", "@RUN:ws2@", "@DIR@/nope"):
        o = run_case(Case(["query", run, "--t", "nan"]), capsys, base, saved_runs)
        assert o.rc == 2 and not o.problems and "--t 'nan'" in o.err, o


#: Inputs that break the contract in files other than cli.py and params.py, reported to the
#: lead and kept out of the strategies above (2026-12-20): argv (placeholders as in
#: :class:`Case`), words the error must hold if it is refused, whether it must be refused, and
#: what happened. Two more are reported but not run here, as they take the machine:
#: ``run gym:water-reservoir-v0 ra --set 'domain.env_kwargs={"nO": 1000000000}' --show-config``
#: (the environment allocates gigabytes, then hangs) and ``evaluate GYM_RUN_DIR --episodes
#: 1000000000000`` (simulates forever: ``reevaluate_run`` never checks the budget of the new
#: ``eval_episodes``).
#: Defects the fuzzing found outside cli.py and params.py, fixed since: each refused in one line
#: naming the option.
FIXED: dict[str, tuple[list[str], list[str], bool, str]] = {
    "pgpe-exact": (
        ["run", "lqg2", "ra", "--set", "exploration=parameter", "directions=2", "max_iter=3",
         "--out", "@DIR@/out"],
        ["exploration"], False,
        "a traceback: AttributeError: 'RAConfig' object has no attribute 'horizon' "
        "(bindings.py, the PGPE oracle in the exact setting; pfa and pmga alike)",
    ),
    "gym-time_limit-huge": (
        ["run", GYM, "ra", "--set", 'domain.env_kwargs={"time_limit": 1000000000000}',
         "--show-config"],
        ["time_limit"], True,
        "exit 1, out of memory: GymDomain._inspect -> step_weights allocates the horizon",
    ),
    "pmga-n_points-huge": (
        ["run", "lqg2", "pmga", "--set", "n_points=1000000000000", "iterations=1",
         "--out", "@DIR@/out"],
        ["n_points"], True,
        "exit 1, out of memory: pmga.integration_nodes -> simplex_points (check_budget does "
        "not bound n_points)",
    ),
    "gym-time_limit-0": (
        ["describe", GYM, "--set", 'env_kwargs={"time_limit": 0}'],
        ["time_limit"], True,
        "exit 2, but the error is 'max_steps must be >= 1, got 0'",
    ),
    "gym-time_limit-str": (
        ["describe", GYM, "--set", 'env_kwargs={"time_limit": "x"}'],
        ["time_limit"], True,
        "exit 2, but the error is \"invalid literal for int() with base 10: 'x'\"",
    ),
}  # fmt: skip

REPORTED: dict[str, tuple[list[str], list[str], bool, str]] = {
    "gym-nO-negative": (
        ["describe", GYM, "--set", 'env_kwargs={"nO": -1}'],
        ["nO"], True,
        "exit 2, but the error is numpy's 'negative dimensions are not allowed' (DamEnv)",
    ),
    "gym-nO-0": (
        ["run", GYM, "ra", "--set", 'domain.env_kwargs={"nO": 0}', "directions=1",
         "max_iter=1", "episodes=2", "eval_episodes=2", "--out", "@DIR@/out"],
        ["nO"], True,
        "exit 2, but the error is 'k must be a non-negative integer' (describe accepts nO=0)",
    ),

}  # fmt: skip


@pytest.mark.xfail(reason="reported to the lead: a defect outside cli.py and params.py")
@pytest.mark.parametrize(
    ("argv", "needles", "refused", "what"),
    [pytest.param(*v, id=k) for k, v in REPORTED.items() if HAVE_GYM or GYM not in v[0]],
)
def test_reported(argv, needles, refused, what, capsys, base, saved_runs):
    o = run_case(Case(argv, notes={"refused": refused}), capsys, base, saved_runs)
    assert not o.problems and (o.rc == 0 or all(n in o.err for n in needles)), (what, o)


@pytest.mark.parametrize(
    ("argv", "needles", "refused", "what"),
    [pytest.param(*v, id=k) for k, v in FIXED.items() if HAVE_GYM or GYM not in v[0]],
)
def test_fixed(argv, needles, refused, what, capsys, base, saved_runs):
    o = run_case(Case(argv, notes={"refused": refused}), capsys, base, saved_runs)
    assert not o.problems and o.rc == 2 and all(n in o.err for n in needles), (what, o)
