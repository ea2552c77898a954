"""Run configurations as data: defaults per (domain, algorithm), validated overrides.

A configuration is a nested mapping ``{"domain": {...}, "algorithm": {...}, "setting": ...,
"seed": ...}``. Defaults come from the domain's dataclass fields and the algorithm's spec; every key
a user may change is present in the defaults (``mopg run ... --show-config`` prints them), and an
override of any other key is refused with the list of valid ones.
"""

from __future__ import annotations

import copy
import importlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from mopg.domains import domain_family, make_domain
from mopg.results import Result

SETTINGS = ("exact", "sampled")


@dataclass(frozen=True)
class AlgorithmSpec:
    """What the runner needs to know about one algorithm.

    ``settings`` maps each domain family the algorithm runs on to the settings it supports there
    (the first is the default); ``defaults(domain, setting)`` gives every tunable value;
    ``run(domain, cfg, setting=, seed=)`` returns a :class:`Result`; ``evaluate(domain, cfg,
    result, seed)``, when given, returns the returns ``J`` used for the metrics (exact for the LQG,
    the evaluation protocol for the reservoir) instead of the learning-time estimates.
    """

    name: str
    description: str
    settings: Mapping[str, tuple[str, ...]]
    defaults: Callable[[Any, str], dict[str, Any]]
    run: Callable[..., Result]
    evaluate: Callable[..., Any] | None = None

    @property
    def families(self) -> tuple[str, ...]:
        return tuple(self.settings)


def _ws_defaults(domain: Any, setting: str) -> dict[str, Any]:
    del setting
    return {"divisions": domain.default_ws_divisions()}


def _ws_run(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
    from mopg.algorithms.weighted_sum import weighted_sum

    del setting, seed
    return weighted_sum(domain, divisions=int(cfg["divisions"]))


def _lazy(module: str, name: str) -> Callable[..., Any]:
    """The function ``name`` of ``module``, imported on first call (keeps the CLI start fast)."""

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    return call


def _sdp_defaults(domain: Any, setting: str) -> dict[str, Any]:
    from mopg.algorithms import sdp

    del setting
    return {k: v for k, v in sdp.defaults(domain.q).items() if k != "seed"}  # the run's seed


def _sdp_run(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
    from mopg.algorithms.sdp import sdp_front

    del setting
    return sdp_front(domain, **cfg, seed=seed)


def _fitted_q(algorithm: str) -> tuple[Callable[..., Any], Callable[..., Result]]:
    """Defaults and runner of ``fqi`` / ``mofqi`` (:mod:`mopg.algorithms.fqi`)."""

    def defaults(domain: Any, setting: str) -> dict[str, Any]:
        from mopg.algorithms import fqi

        del setting
        return fqi.defaults(domain.q, algorithm)

    def run(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
        from mopg.algorithms import fqi

        del setting
        return fqi.run(domain, cfg, algorithm=algorithm, seed=seed)

    return defaults, run


ALGORITHMS: dict[str, AlgorithmSpec] = {
    "ws": AlgorithmSpec(
        name="ws",
        description="exact weighted-sum reference front (Riccati gain per weight), SPEC §10",
        settings={"lqg": ("exact",)},
        defaults=_ws_defaults,
        run=_ws_run,
    ),
    "sdp": AlgorithmSpec(
        name="sdp",
        description="stochastic dynamic programming reference front of the reservoir, SPEC §10",
        settings={"dam": ("exact",)},
        defaults=_sdp_defaults,
        run=_sdp_run,
    ),
    "ra": AlgorithmSpec(
        name="ra",
        description="Radial algorithm (paper Algorithm 1), SPEC §6",
        settings={"lqg": ("exact", "sampled"), "dam": ("sampled",), "gym": ("sampled",)},
        defaults=_lazy("mopg.experiments.presets", "ra_defaults"),
        run=_lazy("mopg.experiments.presets", "run_ra"),
        evaluate=_lazy("mopg.experiments.presets", "evaluate_policies"),
    ),
    "pfa": AlgorithmSpec(
        name="pfa",
        description="Pareto-following algorithm (paper Algorithm 2), SPEC §7",
        settings={"lqg": ("exact", "sampled"), "dam": ("sampled",), "gym": ("sampled",)},
        defaults=_lazy("mopg.experiments.presets", "pfa_defaults"),
        run=_lazy("mopg.experiments.presets", "run_pfa"),
        evaluate=_lazy("mopg.experiments.presets", "evaluate_policies"),
    ),
    "fqi": AlgorithmSpec(
        "fqi",
        "fitted Q-iteration with Extra-Trees, one run per weight (Ernst et al. 2005), SPEC §11",
        {"dam": ("sampled",)},
        *_fitted_q("fqi"),
    ),
    "mofqi": AlgorithmSpec(
        "mofqi",
        "multi-objective FQI, one regressor with the weight as input (Castelletti et al. 2012)",
        {"dam": ("sampled",)},
        *_fitted_q("mofqi"),
    ),
    "pmga": AlgorithmSpec(
        name="pmga",
        description="Policy-manifold gradient algorithm (paper V, equation (2)), SPEC §9",
        settings={"lqg": ("exact", "sampled"), "dam": ("sampled",)},
        defaults=_lazy("mopg.algorithms.pmga", "pmga_defaults"),
        run=_lazy("mopg.algorithms.pmga", "run_pmga"),
        evaluate=_lazy("mopg.algorithms.pmga", "evaluate_pmga"),
    ),
}


def algorithm_spec(name: str) -> AlgorithmSpec:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def domain_defaults(name: str) -> dict[str, Any]:
    """The domain's constructor options with their default values (its dataclass fields)."""
    dom = make_domain(name)
    if hasattr(dom, "options"):  # gym:ENV_ID: the options as given, None = the environment's
        return dom.options()
    hidden = ("name", "q", *getattr(dom, "config_hidden", ()))
    return {f.name: getattr(dom, f.name) for f in fields(dom) if f.name not in hidden}


def default_config(domain: str, algorithm: str, setting: str | None = None, seed: int = 0) -> dict:
    """The full default configuration of a run; ``setting=None`` picks the algorithm's first."""
    family, _ = domain_family(domain)
    spec = algorithm_spec(algorithm)
    if family not in spec.families:
        raise ValueError(
            f"algorithm {algorithm!r} does not run on {domain!r}; it supports domain families: "
            f"{', '.join(spec.families)}"
        )
    allowed = spec.settings[family]
    if setting is None:
        setting = allowed[0]
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; valid settings: {', '.join(SETTINGS)}")
    if setting not in allowed:
        raise ValueError(
            f"algorithm {algorithm!r} supports --setting {' or '.join(allowed)} only on {domain!r}"
        )
    dom = make_domain(domain)
    return {
        "domain": {"name": domain, **domain_defaults(domain)},
        "algorithm": {"name": algorithm, **spec.defaults(dom, setting)},
        "setting": setting,
        "seed": int(seed),
    }


def parse_value(text: str, default: Any, key: str) -> Any:
    """Parse ``text`` into the type of ``default`` (bool, int, float, str, list, or JSON for None)."""
    try:
        if isinstance(default, bool):
            low = text.strip().lower()
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ValueError
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            value = float(text)
            if value != value:
                raise ValueError
            return value
        if isinstance(default, str):
            return text
        if isinstance(default, (list, tuple)):
            body = text.strip()
            if not body.startswith("["):
                body = f"[{body}]"  # accept v1,v2,... as well as a JSON list
            value = json.loads(body)
            if not isinstance(value, list):
                raise ValueError
            return value
        return json.loads(text)
    except ValueError:
        kind = type(default).__name__ if default is not None else "JSON value"
        raise ValueError(f"malformed value {text!r} for {key}: expected {kind}") from None


def _check_type(value: Any, default: Any, key: str) -> Any:
    """Validate a value from a config file against the default's type."""
    if default is None or isinstance(default, (list, tuple, dict)):
        return value
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ValueError(f"malformed value {value!r} for {key}: expected {type(default).__name__}")
    return value


def _resolve_key(config: Mapping[str, Any], key: str) -> tuple[str | None, str]:
    """Map ``section.key`` or a bare key to (section, key); ``None`` section for top-level keys."""
    sections = ("domain", "algorithm")
    if "." in key:
        section, sub = key.split(".", 1)
        if section in sections and sub in config[section] and sub != "name":
            return section, sub
    elif key in ("seed",):
        return None, key
    else:
        hits = [s for s in sections if key in config[s] and key != "name"]
        if len(hits) == 1:
            return hits[0], key
        if len(hits) > 1:
            raise ValueError(
                f"ambiguous config key {key!r}; write {' or '.join(f'{s}.{key}' for s in hits)}"
            )
    valid = ["seed"] + [f"{s}.{k}" for s in sections for k in config[s] if k != "name"]
    raise ValueError(f"unknown config key {key!r}; valid keys: {', '.join(valid)}")


def apply_sets(config: dict, assignments: list[str]) -> dict:
    """Apply ``key=value`` overrides (``--set``) to a copy of ``config``."""
    out = copy.deepcopy(config)
    for item in assignments:
        if "=" not in item:
            raise ValueError(f"malformed --set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        section, sub = _resolve_key(out, key.strip())
        target = out if section is None else out[section]
        target[sub] = parse_value(text.strip(), target[sub], key.strip())
    _check_seed(out["seed"])
    return out


def _check_seed(seed: int) -> None:
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")


def load_config_file(path: str | Path) -> dict[str, Any]:
    """Read a JSON or TOML config file (same nested layout as ``--show-config``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read config file {str(p)!r}: {exc.strerror}") from None
    try:
        if p.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                import tomli as tomllib
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except Exception as exc:
        kind = "TOML" if p.suffix.lower() == ".toml" else "JSON"
        raise ValueError(f"config file {str(p)!r} is not valid {kind}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(p)!r} must hold a mapping at the top level")
    return data


def apply_file(config: dict, data: Mapping[str, Any]) -> dict:
    """Merge the mapping of a config file into ``config``, validating every key and type.

    ``setting`` in the file is read by the caller before the defaults are built; names must agree.
    """
    out = copy.deepcopy(config)
    for key, value in data.items():
        if key in ("domain", "algorithm"):
            if not isinstance(value, dict):
                raise ValueError(f"config file section {key!r} must be a mapping")
            for sub, v in value.items():
                if sub == "name":
                    if v != out[key]["name"]:
                        raise ValueError(
                            f"config file names {key} {v!r} but the command line says "
                            f"{out[key]['name']!r}"
                        )
                    continue
                section, sub = _resolve_key(out, f"{key}.{sub}")
                out[section][sub] = _check_type(v, out[section][sub], f"{key}.{sub}")
        elif key == "seed":
            out["seed"] = _check_type(value, 0, "seed")
            _check_seed(out["seed"])
        elif key == "setting":
            if value not in SETTINGS:
                raise ValueError(
                    f"unknown setting {value!r}; valid settings: {', '.join(SETTINGS)}"
                )
        else:
            _resolve_key(out, key)  # raises with the valid keys
    return out
