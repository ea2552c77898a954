"""Run configurations: the one route from names and overrides to a :class:`RunConfig`.

A run's configuration is a nested mapping ``{"domain": {...}, "algorithm": {...}, "setting": ...,
"seed": ...}`` (what ``mopg run ... --show-config`` prints, ``--config FILE`` reads and
``result.json`` records). The ``algorithm`` section holds the fields of a typed config
(:mod:`mopg.params`): the algorithm's own (:mod:`mopg.experiments.algorithm_configs`) combined,
where the domain has one, with its sampling protocol (:func:`mopg.experiments.defaults.
protocol_config`).

:func:`resolve` is the route every run takes: the overrides (``--config`` values, ``--set
key=value`` texts) are sorted into domain options and algorithm fields by the field types of the
domain's class and of the config class, the domain is built **once** with its final options,
the defaults of (domain family, algorithm, setting) (:func:`mopg.experiments.defaults.
algorithm_defaults`) are overridden, and the typed config is validated once. The mapping forms
(:func:`from_dict`, :func:`default_config`, :func:`apply_sets`) go through it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mopg.domains import domain_class, make_domain
from mopg.experiments import defaults
from mopg.experiments.algorithm_configs import (
    ALGORITHMS,
    FQIConfig,
    LimitConfig,
    MOFQIConfig,
    PFAConfig,
    PMGAConfig,
    RAConfig,
    SDPConfig,
    WSConfig,
)
from mopg.params import Config, coerce, combine, parse_text

__all__ = [
    "ALGORITHMS", "SETTINGS", "FQIConfig", "LimitConfig", "MOFQIConfig", "PFAConfig",
    "PMGAConfig", "RAConfig", "RunConfig", "SDPConfig", "WSConfig", "algorithm_config",
    "apply_sets", "build_domain", "config_class", "default_config",
    "domain_option_types", "from_dict", "load_config_file", "resolve",
]  # fmt: skip

SETTINGS = ("exact", "sampled")


def check_algorithm(name: str) -> str:
    """``name`` if it is an algorithm, else a one-line error listing them."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    return name


@functools.cache
def _combined(algorithm: type[Config], protocol: type[Config] | None) -> type[Config]:
    if protocol is None:
        return algorithm
    return combine(f"{algorithm.__name__.removesuffix('Config')}{protocol.__name__}", algorithm,
                   protocol)  # fmt: skip


def config_class(domain_cls: type, algorithm: str, setting: str) -> type[Config]:
    """The typed config of ``algorithm`` on domains of class ``domain_cls`` in ``setting``
    (the algorithm's config combined with the domain's sampling protocol)."""
    protocol = defaults.protocol_config(domain_cls, check_algorithm(algorithm), setting)
    return _combined(ALGORITHMS[algorithm][0], protocol)


def check_setting(domain_cls: type, name: str, algorithm: str, setting: str | None) -> str:
    """The setting of a run (``None``: the algorithm's default on the domain), validated."""
    allowed = defaults.settings(domain_cls, check_algorithm(algorithm))
    if not allowed:
        runs_on = "the domains that list it" if algorithm != "ws" else "lqgQ"
        raise ValueError(f"algorithm {algorithm!r} does not run on {name!r} ({runs_on})")
    if setting is None:
        return allowed[0]
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; valid settings: {', '.join(SETTINGS)}")
    if setting not in allowed:
        raise ValueError(
            f"algorithm {algorithm!r} supports --setting {' or '.join(allowed)} only on {name!r}"
        )
    return setting


def domain_option_types(domain_cls: type, *, hidden: bool = False) -> dict[str, Any]:
    """The options of a domain class (its ``domain`` config section) and their types: its
    constructor's dataclass fields but ``name`` and the class's ``hidden_options`` (with
    ``hidden``: those too, but ``q``, which the domain's name fixes — what ``mopg evaluate`` and
    ``mopg describe`` accept)."""
    hidden_options = set(getattr(domain_cls, "hidden_options", ()))  # a class attribute, optional
    skip = {"name"} | (hidden_options & {"q"} if hidden else hidden_options)
    if not dataclasses.is_dataclass(domain_cls):
        return {}
    hints = typing.get_type_hints(domain_cls)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(domain_cls)
            if f.init and f.name not in skip}  # fmt: skip


# ------------------------------------------------------------------------------ the route
@dataclass(frozen=True)
class RunConfig:
    """One run, fully typed: the domain (built once), the algorithm and its validated config
    (``params``), the setting and the seed. :meth:`to_dict` is the nested mapping."""

    domain: Any
    algorithm: str
    setting: str
    seed: int
    params: Config

    def to_dict(self) -> dict[str, Any]:
        """The run's configuration as ``--show-config`` prints it and ``result.json`` keeps it."""
        return {
            "domain": {"name": self.domain.name, **self.domain.options()},
            "algorithm": {"name": self.algorithm, **self.params.to_dict()},
            "setting": self.setting,
            "seed": self.seed,
        }


def _sort_key(key: str, domain_keys: Mapping[str, Any], alg_keys: Mapping[str, Any]) -> tuple:
    """``(section, key)`` of an override key: ``section.key``, a bare key found in one section
    only, or ``seed``; a one-line error naming the valid keys otherwise."""
    sections = {"domain": domain_keys, "algorithm": alg_keys}
    if "." in key:
        section, sub = key.split(".", 1)
        if section in sections and sub in sections[section]:
            return section, sub
    elif key == "seed":
        return None, key
    else:
        hits = [s for s, keys in sections.items() if key in keys]
        if len(hits) == 1:
            return hits[0], key
        if len(hits) > 1:
            raise ValueError(
                f"ambiguous config key {key!r}; write {' or '.join(f'{s}.{key}' for s in hits)}"
            )
    valid = ["seed"] + [f"{s}.{k}" for s, keys in sections.items() for k in keys]
    raise ValueError(f"unknown config key {key!r}; valid keys: {', '.join(valid)}")


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return seed


def resolve(
    domain: str,
    algorithm: str,
    *,
    setting: str | None = None,
    seed: int | None = None,
    values: Mapping[str, Any] | None = None,
    sets: Sequence[str] = (),
) -> RunConfig:
    """The run ``algorithm`` on the domain named ``domain``: its defaults there, then ``values``
    (a mapping in the layout of ``--show-config``: typed values, e.g. a config file's), then
    ``seed``, then ``sets`` (``key=value`` texts, each parsed by the type of its field). The
    domain is built once, with its final options; every value is validated once."""
    cls = domain_class(domain)
    check_algorithm(algorithm)
    values = dict(values or {})
    setting = check_setting(cls, domain, algorithm, setting or values.get("setting"))
    domain_keys = domain_option_types(cls)
    alg_keys = config_class(cls, algorithm, setting).field_types()
    options: dict[str, Any] = {}
    params: dict[str, Any] = {}
    run_seed = 0 if seed is None else _check_seed(seed)
    for key, value in values.items():
        if key in ("domain", "algorithm"):
            if not isinstance(value, Mapping):
                raise ValueError(f"config section {key!r} must be a mapping")
            for sub, v in value.items():
                if sub == "name":
                    expected = domain if key == "domain" else algorithm
                    if v != expected:
                        raise ValueError(f"the config names {key} {v!r} but the command line "
                                         f"says {expected!r}")  # fmt: skip
                    continue
                section, sub = _sort_key(f"{key}.{sub}", domain_keys, alg_keys)
                tp = (domain_keys if section == "domain" else alg_keys)[sub]
                target = options if section == "domain" else params
                target[sub] = v if tp is Any else coerce(v, tp, f"{key}.{sub}")
        elif key == "seed":
            if seed is None:
                run_seed = _check_seed(value)
        elif key == "setting":
            if value not in SETTINGS:
                raise ValueError(
                    f"unknown setting {value!r}; valid settings: {', '.join(SETTINGS)}"
                )
        else:
            _sort_key(key, domain_keys, alg_keys)  # raises with the valid keys
            raise ValueError(f"config key {key!r} belongs in a section: write it as "
                             f"domain.{key} or algorithm.{key}")  # fmt: skip
    for item in sets:
        if "=" not in item:
            raise ValueError(f"malformed --set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        section, sub = _sort_key(key.strip(), domain_keys, alg_keys)
        if section is None:
            run_seed = _check_seed(parse_text(text, int, sub))
        elif section == "domain":
            options[sub] = parse_text(text, domain_keys[sub], key.strip())
        else:
            params[sub] = parse_text(text, alg_keys[sub], key.strip())
    dom = make_domain(domain, **options)
    cfg = algorithm_config(dom, algorithm, setting, **params)
    return RunConfig(domain=dom, algorithm=algorithm, setting=setting, seed=run_seed, params=cfg)


def from_dict(config: Mapping[str, Any]) -> RunConfig:
    """The :class:`RunConfig` of a configuration mapping (``result.json``'s, a cache entry's):
    every value of it taken as given, the domain built once."""
    section = config.get("algorithm")
    if not isinstance(section, Mapping) or not isinstance(config.get("domain"), Mapping):
        raise ValueError("a run configuration needs 'domain' and 'algorithm' sections")
    return resolve(config["domain"]["name"], section["name"], setting=config.get("setting"),
                   seed=config.get("seed", 0), values=config)  # fmt: skip


def default_config(domain: str, algorithm: str, setting: str | None = None, seed: int = 0) -> dict:
    """The full default configuration of a run; ``setting=None`` picks the algorithm's first."""
    rc = resolve(domain, algorithm, setting=setting, seed=seed)
    rc.domain.close()
    return rc.to_dict()


def algorithm_config(
    domain: Any, algorithm: str, setting: str | None = None, **overrides: Any
) -> Any:
    """The typed config of ``algorithm`` on the built ``domain``: its defaults there, then
    ``overrides`` (Python values), validated."""
    setting = check_setting(type(domain), domain.name, algorithm, setting)
    cls = config_class(type(domain), algorithm, setting)
    values = defaults.algorithm_defaults(domain, algorithm, setting)
    if overrides.get("exploration", values.get("exploration")) == "parameter":
        values.update(defaults.parameter_defaults(domain, algorithm, setting))
    if "weights" not in overrides and overrides.keys() & {"directions", "preferences"}:
        values.pop("weights", None)  # a preset's explicit chains yield to the grid asked for
    return cls.from_mapping({**values, **overrides}, where="algorithm")


def apply_sets(config: Mapping[str, Any], assignments: Sequence[str]) -> dict:
    """``config`` with ``key=value`` overrides (``--set``) applied, validated."""
    rc = resolve(config["domain"]["name"], config["algorithm"]["name"],
                 setting=config["setting"], values=config, sets=assignments)  # fmt: skip
    rc.domain.close()
    return rc.to_dict()


def build_domain(config: Mapping[str, Any]) -> Any:
    """The domain a configuration names, built with its options."""
    options = {k: v for k, v in config["domain"].items() if k != "name"}
    return make_domain(config["domain"]["name"], **options)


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
