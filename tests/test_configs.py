"""The one route from a command line to the algorithm (mopg.experiments.configs.resolve): each
override lands in its section with its type, the domain is built once, and what
``--show-config`` prints is exactly what the algorithm receives, for every (domain family,
algorithm, setting)."""

from __future__ import annotations

import importlib.util
import json

import pytest

import mopg.experiments.algorithms as algorithms
from mopg.cli import main
from mopg.domains import LQG, GymDomain, Reservoir
from mopg.experiments import defaults
from mopg.experiments.configs import (
    ALGORITHMS,
    apply_sets,
    default_config,
    from_dict,
    resolve,
)

HAVE_GYM = importlib.util.find_spec("mo_gymnasium") is not None
DOMAINS = ["lqg2", "lqg3", "dam2", "dam3"] + (["gym:water-reservoir-v0"] if HAVE_GYM else [])
CLASSES = {"lqg2": LQG, "lqg3": LQG, "dam2": Reservoir, "dam3": Reservoir,
           "gym:water-reservoir-v0": GymDomain}  # fmt: skip
CASES = [
    (d, a, s)
    for d in DOMAINS
    for a in ALGORITHMS
    for s in defaults.settings(CLASSES[d], a)
    if not (d == "lqg3" and a == "ws")  # 5151 weights: the same code path as lqg2's, slower
]


class _Stop(ValueError):
    """Raised by the captured runner so that nothing runs."""


@pytest.mark.parametrize(("domain", "algorithm", "setting"), CASES)
def test_show_config_is_what_the_algorithm_receives(
    domain, algorithm, setting, capsys, monkeypatch, tmp_path
):
    rc = main(["run", domain, algorithm, "--setting", setting, "--show-config"])
    shown = json.loads(capsys.readouterr().out)
    assert rc == 0
    received: dict = {}

    def capture(dom, cfg, *, setting, seed):
        received.update(domain={"name": dom.name, **dom.options()},
                        algorithm={"name": algorithm, **cfg.to_dict()},
                        setting=setting, seed=seed)  # fmt: skip
        raise _Stop("captured")

    monkeypatch.setitem(algorithms.RUNNERS, algorithm, capture)
    out = tmp_path / "out"
    assert main(["run", domain, algorithm, "--setting", setting, "--out", str(out)]) == 2
    assert "captured" in capsys.readouterr().err
    assert json.loads(json.dumps(received)) == shown
    assert not out.exists()


def _count_constructions(monkeypatch, cls) -> list[int]:
    calls = [0]
    original = cls.__post_init__

    def counted(self, *args, **kwargs):
        calls[0] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cls, "__post_init__", counted)
    return calls


def test_lqg_run_builds_its_domain_once(monkeypatch, tmp_path, capsys):
    calls = _count_constructions(monkeypatch, LQG)
    rc = main(["run", "lqg2", "ra", "--set", "alpha=0.3", "--out", str(tmp_path / "r")])
    assert rc == 0, capsys.readouterr().err
    assert calls[0] == 1


@pytest.mark.skipif(not HAVE_GYM, reason="mo_gymnasium is not installed")
def test_gym_run_builds_its_domain_once(monkeypatch, tmp_path, capsys):
    calls = _count_constructions(monkeypatch, GymDomain)
    argv = ["run", "gym:water-reservoir-v0", "ra", "--set", "max_steps=6000", "directions=2",
            "max_iter=2", "eval_episodes=5", "--out", str(tmp_path / "g")]  # fmt: skip
    rc = main(argv)
    assert rc == 0, capsys.readouterr().err
    assert calls[0] == 1


def test_overrides_land_in_their_sections_with_their_types():
    rc = resolve("lqg2", "ra", setting="sampled", sets=["alpha=0.3", "domain.gamma=0.95",
                                                       "seed=4", "theta0=-0.5,0,0,-0.5"])  # fmt: skip
    assert rc.params.alpha == 0.3 and rc.domain.gamma == 0.95 and rc.seed == 4
    assert rc.params.theta0 == (-0.5, 0.0, 0.0, -0.5)
    # defaults that depend on the domain follow its final options (one domain, built once)
    short = resolve("lqg2", "ra", setting="sampled", sets=["domain.horizon=20"])
    assert short.domain.horizon == 20 and short.params.horizon == 20


def test_bad_overrides_are_refused_naming_the_key():
    with pytest.raises(ValueError, match="unknown config key 'nope'"):
        resolve("lqg2", "ra", sets=["nope=1"])
    with pytest.raises(ValueError, match="ambiguous config key 'horizon'"):
        resolve("lqg2", "ra", setting="sampled", sets=["horizon=20"])
    with pytest.raises(ValueError, match="alpha must be > 0"):
        resolve("lqg2", "ra", sets=["alpha=-1"])
    with pytest.raises(ValueError, match="malformed value"):
        resolve("lqg2", "ra", sets=["max_iter=1.5"])


def test_mapping_forms_round_trip():
    cfg = default_config("dam2", "pmga")
    assert from_dict(cfg).to_dict() == cfg
    changed = apply_sets(cfg, ["iterations=3", "eval_episodes=50"])
    assert changed["algorithm"]["iterations"] == 3 and changed["algorithm"]["eval_episodes"] == 50
    assert {k: v for k, v in changed["algorithm"].items() if k not in ("iterations",
            "eval_episodes")} == {k: v for k, v in cfg["algorithm"].items() if k not in (
            "iterations", "eval_episodes")}  # fmt: skip


def test_a_grid_asked_for_replaces_a_presets_chains(monkeypatch):
    """A preset's explicit chains (``weights``) yield to ``directions`` or ``preferences`` set by
    the user, which they would otherwise override without a word; ``weights`` set by the user,
    and a saved configuration's, are kept."""
    preset = {"weights": [[1.0, 0.0], [0.0, 1.0]]}
    monkeypatch.setattr(defaults, "parameter_defaults", lambda *args: dict(preset))
    base = ("exploration=parameter",)

    def weights(*sets: str):
        rc = resolve("lqg2", "ra", setting="sampled", sets=(*base, *sets))
        return rc, rc.params.weights

    rc, w = weights()
    assert w == ((1.0, 0.0), (0.0, 1.0))
    assert from_dict(rc.to_dict()).params.weights == w  # a saved run keeps its chains
    rc, w = weights("directions=3")
    assert w is None and rc.params.directions == 3
    assert weights("preferences=uniform")[1] is None
    assert weights("directions=3", "weights=[[0.5,0.5]]")[1] == ((0.5, 0.5),)
