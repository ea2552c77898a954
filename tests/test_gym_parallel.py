"""Gym domains stepping their environments in worker processes (the domain option ``workers``,
:mod:`mopg.domains.gym.workers`): the numbers are those of the in-process pool bit for bit
(rollouts with and without scores, the parameter-exploring path, whose deterministic controllers
run whole in the workers, the observation statistics, whole runs), the option is validated in
one line, and the workers stop cleanly — on ``close``, when the domain is collected, at exit,
after one of them dies or fails, after Ctrl-C — and start from a worker of the process-pool
backend of ``mopg reproduce`` (and of Ray)."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import textwrap
from multiprocessing.connection import Connection

import numpy as np
import pytest

from mopg.estimators import rollout
from mopg.pgpe import deterministic_returns

MC = "mo-mountaincarcontinuous-v0"
HOPPER = "mo-hopper-2d-v4"


@pytest.fixture(scope="module")
def mo_gym():
    return pytest.importorskip("mo_gymnasium")


def _domain(env_id: str = MC, **options):
    from mopg.domains.gym import make_gym_domain

    return make_gym_domain(env_id, **options)


def _reaped(pid: int) -> bool:
    """Whether ``pid`` is gone: exited and reaped (a zombie still has its ``/proc`` entry)."""
    return not os.path.exists(f"/proc/{pid}")


def _batches(dom, theta: np.ndarray) -> list:
    """The rollouts a learning run makes: Gaussian with scores (G(PO)MDP online, more episodes
    than ``max_envs``), returns alone, and PGPE's deterministic controllers."""
    policy = dom.policy()
    dom.start_learning()
    a = rollout(dom, policy, theta, episodes=3, horizon=120, rng=np.random.default_rng(5),
                gpomdp=True, contributions=True)  # fmt: skip
    b = rollout(dom, policy, theta, episodes=2, horizon=dom.horizon,
                rng=np.random.default_rng(6), scores=False)  # fmt: skip
    R, steps = deterministic_returns(dom, dom.policy(variance="fixed"), theta[:, :-1],
                                     horizon=dom.horizon, rng=np.random.default_rng(7))  # fmt: skip
    dom.freeze()
    J = dom.evaluate_policies(theta, episodes=2, rng=np.random.default_rng(8))
    return [a.returns, a.score_sum, a.gpomdp_grad, a.gpomdp_episodes, a.steps, b.returns,
            b.steps, R, steps, J, dict(dom.run_state())]  # fmt: skip


def _same(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    return np.array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("workers", [2, 3])
def test_mountain_car_rollouts_equal_the_in_process_ones(mo_gym, workers):
    """Running observation statistics (updated by every learning step), groups of episodes
    beyond ``max_envs``, slices of unequal length (3 workers), episodes that end early."""
    theta = np.array([[0.0, 0.0, 3.0, 0.0], [0.2, 0.1, 5.0, 0.0], [-0.1, 0.0, 0.0, 0.0]])
    opts = {"variance": "logistic", "tau": 0.5, "obs_norm": "running", "max_envs": 4}
    serial, parallel = _domain(**opts), _domain(**opts, workers=workers)
    try:
        a, b = _batches(serial, theta), _batches(parallel, theta)
        assert parallel._workers is not None and len(parallel._workers.pids) == workers - 1
    finally:
        serial.close()
        parallel.close()
    assert a[4] is not None and a[4] < 3 * 3 * 120  # some episodes reached the goal early
    for x, y in zip(a, b, strict=True):
        assert _same(x, y)
    assert a[-1]["obs_count"] > 0


def test_hopper_episodes_equal_the_in_process_ones(mo_gym):
    pytest.importorskip("mujoco")
    serial, parallel = _domain(HOPPER, horizon=50), _domain(HOPPER, horizon=50, workers=2)
    theta = np.random.default_rng(0).normal(0.0, 0.05, (3, serial.policy().d))
    try:
        out = [rollout(d, d.policy(), theta, episodes=2, horizon=50, rng=np.random.default_rng(1))
               for d in (serial, parallel)]  # fmt: skip
    finally:
        serial.close()
        parallel.close()
    assert np.array_equal(out[0].returns, out[1].returns) and out[0].steps == out[1].steps
    assert np.array_equal(out[0].score_sum, out[1].score_sum)


def _controller_batches(dom, theta: np.ndarray, horizon: int) -> list:
    """PGPE's rollouts of deterministic controllers (one episode each) while learning, twice
    (the second standardised by what the first recorded), then a deterministic evaluation of
    three episodes per controller; the returns, the steps, the observations recorded (each
    rollout's, in order) and the statistics, and the generator's next draw."""
    from mopg.policies import MeanActionPolicy

    pol = dom.policy(variance="fixed")
    rng = np.random.default_rng(11)
    dom.start_learning()
    out = []
    for _ in range(2):
        R, steps = deterministic_returns(dom, pol, theta, horizon=horizon, rng=rng)
        out += [R, steps, np.concatenate(dom._norm._pending)]
    dom.freeze()
    batch = rollout(dom, MeanActionPolicy(pol), theta[:4], episodes=3, horizon=horizon, rng=rng,
                    scores=False)  # fmt: skip
    dom._norm.fold()
    return [*out, batch.returns, batch.steps, batch.score_sum, dom._norm.count, dom._norm.mean,
            dom._norm.m2, rng.random()]  # fmt: skip


@pytest.mark.parametrize(
    ("env_id", "options", "workers"),
    [(HOPPER, {"obs_norm": "running"}, 2), (HOPPER, {"obs_norm": "running"}, 3),
     (MC, {"features": "rbf", "centres": [[-0.5, 0.0], [0.3, 0.05]], "widths": [0.5],
           "clip_actions": False}, 2)],
    ids=["hopper-2", "hopper-3", "mountain-car-rbf-bounds-unclipped"],
)  # fmt: skip
def test_deterministic_controllers_run_whole_in_the_workers_bit_for_bit(
    mo_gym, monkeypatch, env_id, options, workers
):
    """The workers run parameter exploration's episodes whole (no exchange between steps), with
    the numbers of workers=1: returns, steps (episodes that end early), the observations the
    running statistics record and their order, and the draws; blocks of controllers of unequal
    size (3 workers) and several episodes per controller (the deterministic evaluation)."""
    if env_id == HOPPER:
        pytest.importorskip("mujoco")
    from mopg.domains.gym.workers import EnvWorkers

    calls = []
    real = EnvWorkers.rollout

    def spy(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(EnvWorkers, "rollout", spy)
    horizon = 60 if env_id == HOPPER else 150
    serial, parallel = _domain(env_id, **options), _domain(env_id, **options, workers=workers)
    theta = np.random.default_rng(0).normal(0.0, 0.4, (7, serial.policy(variance="fixed").d))
    try:
        a = _controller_batches(serial, theta, horizon)
        assert calls == []
        b = _controller_batches(parallel, theta, horizon)
        assert calls == [1, 1, 1]  # every rollout ran whole in the workers
    finally:
        serial.close()
        parallel.close()
    if env_id == HOPPER:  # some episodes ended early, differently
        assert a[1] < 7 * horizon and a[1] != a[4]
    for x, y in zip(a, b, strict=True):
        assert _same(x, y)


def test_other_policies_and_layouts_take_the_stepped_loop(mo_gym):
    """Action noise (its draws are the run's process's), and parameters whose columns are not
    contiguous, decline the whole-episode path; the stepped loop gives the same numbers."""
    from mopg.domains.gym.domain import GymDomain, ParallelGymDomain
    from mopg.policies import MeanActionPolicy
    from mopg.simulator import FastReturns

    serial, parallel = _domain(), _domain(workers=2)
    assert type(serial) is GymDomain and not isinstance(serial, FastReturns)
    assert type(parallel) is ParallelGymDomain and isinstance(parallel, FastReturns)
    pol = parallel.policy(variance="fixed")
    wide = np.zeros((2, 2 * pol.d))
    wide[:, ::2] = [[0.0, 0.0, 3.0], [0.1, 0.0, 5.0]]
    g = np.random.default_rng(0)
    assert parallel.simulate_returns(pol, wide[:, ::2], episodes=1, horizon=5, rng=g) is None
    assert parallel.simulate_returns(MeanActionPolicy(pol), wide[:, ::2], episodes=1,
                                     horizon=5, rng=g) is None  # fmt: skip
    assert g.random() == np.random.default_rng(0).random()  # a decline draws nothing
    try:
        out = [
            [rollout(d, d.policy(variance="fixed"), wide[:, ::2], episodes=3, horizon=200,
                     rng=np.random.default_rng(4), scores=False).returns,
             deterministic_returns(d, d.policy(variance="fixed"), wide[:, ::2], horizon=200,
                                   rng=np.random.default_rng(5))]
            for d in (serial, parallel)
        ]  # fmt: skip
    finally:
        serial.close()
        parallel.close()
    assert _same(out[0][0], out[1][0]) and _same(out[0][1][0], out[1][1][0])
    assert out[0][1][1] == out[1][1][1]


def test_a_run_with_workers_equals_the_in_process_run(mo_gym):
    from mopg.experiments.configs import apply_sets, default_config
    from mopg.experiments.runner import run_config

    sets = ["directions=2", "episodes=4", "max_iter=2", "max_steps=6000", "eval_episodes=2",
            "domain.obs_norm=running", "domain.horizon=300", "theta0=[0,0,3,0]"]  # fmt: skip
    config = default_config(f"gym:{MC}", "ra", seed=3)
    assert "workers" not in config["domain"]  # the default is not recorded: keys unchanged
    serial = run_config(apply_sets(config, sets))
    with_workers = apply_sets(config, [*sets, "domain.workers=2"])
    assert with_workers["domain"]["workers"] == 2
    parallel = run_config(with_workers)
    assert np.array_equal(serial.result.J, parallel.result.J)
    assert np.array_equal(serial.result.theta, parallel.result.theta)
    for key in ("samples", "hypervolume", "domain_state"):
        assert serial.summary[key] == parallel.summary[key]


def test_a_parameter_exploring_run_with_workers_equals_the_in_process_run(mo_gym):
    from mopg.experiments.configs import apply_sets, default_config
    from mopg.experiments.runner import run_config

    sets = ["exploration=parameter", "directions=2", "episodes=4", "max_iter=3",
            "max_steps=6000", "eval_episodes=2", "domain.obs_norm=running",
            "domain.horizon=300"]  # fmt: skip
    config = default_config(f"gym:{MC}", "ra", seed=4)
    serial = run_config(apply_sets(config, sets))
    parallel = run_config(apply_sets(config, [*sets, "domain.workers=2"]))
    assert np.array_equal(serial.result.J, parallel.result.J)
    assert np.array_equal(serial.result.theta, parallel.result.theta)
    for key in ("samples", "hypervolume", "domain_state", "hyper_sigma"):
        assert serial.summary[key] == parallel.summary[key]


@pytest.mark.parametrize("bad", [-1, 1.5, "two", True, None])
def test_the_option_is_validated_in_one_line(mo_gym, bad):
    with pytest.raises(ValueError, match=r"workers must be 1 .*'auto'") as info:
        _domain(workers=bad)
    assert "\n" not in str(info.value)


def test_auto_is_one_worker_per_core_and_starts_nothing_until_reset(mo_gym):
    from mopg.domains.gym.workers import available_cores

    dom = _domain(workers="auto")
    assert dom.workers == available_cores() == _domain(workers=0).workers
    assert dom._workers is None and dom.options()["workers"] == "auto"
    assert "workers" not in _domain(workers=1).options()


def test_close_and_collection_reap_the_workers(mo_gym):
    dom = _domain(workers=2)
    dom.reset(4, np.random.default_rng(0))
    pids = dom._workers.pids
    dom.close()
    assert dom._workers is None and all(_reaped(p) for p in pids)
    dom.reset(3, np.random.default_rng(0))  # a new reset starts new workers
    pids = dom._workers.pids
    del dom
    gc.collect()
    assert all(_reaped(p) for p in pids)


def test_workers_stop_when_the_program_exits_without_close(mo_gym):
    script = textwrap.dedent(f"""
        import numpy as np
        from mopg.domains.gym import make_gym_domain
        dom = make_gym_domain({MC!r}, workers=3)
        dom.reset(4, np.random.default_rng(0))
        print(*dom._workers.pids)
    """)  # a top-level script, no __main__ guard
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    pids = [int(p) for p in out.stdout.split()]
    assert len(pids) == 2 and all(_reaped(p) for p in pids)


def test_a_dead_or_failing_worker_is_one_line_and_stops_the_others(mo_gym):
    from mopg.domains.gym.workers import EnvWorkerError

    dom = _domain(workers=3)
    try:
        s = dom.reset(6, np.random.default_rng(0))
        first, second = dom._workers.pids
        os.kill(second, signal.SIGKILL)
        with pytest.raises(EnvWorkerError, match=r"worker 2 of 2 .* killed by signal 9") as info:
            dom.step(s, np.zeros((6, 1)), np.random.default_rng(0))
        assert "\n" not in str(info.value) and _reaped(first) and _reaped(second)
        dom.reset(6, np.random.default_rng(0))
        workers, pids = dom._workers, dom._workers.pids
        bad = np.zeros((6, 2), dtype=np.float32)  # two numbers per action: the workers refuse
        with pytest.raises(EnvWorkerError, match=r"worker 1 of 2: ValueError: .*reshape"):
            workers.step(bad, np.zeros((6, 2)), np.zeros(6, bool))
        assert workers.closed and all(_reaped(p) for p in pids)
    finally:
        dom.close()


def test_ctrl_c_mid_step_kills_the_workers_and_the_next_rollout_is_exact(mo_gym, monkeypatch):
    theta = np.array([[0.0, 0.0, 3.0, 0.0]])
    serial, dom = _domain(), _domain(workers=2)
    try:
        expected = rollout(serial, serial.policy(), theta, episodes=4, horizon=200,
                           rng=np.random.default_rng(1))  # fmt: skip
        s = dom.reset(4, np.random.default_rng(0))
        pids = dom._workers.pids
        real = Connection.recv_bytes

        def interrupted(self, *args):
            monkeypatch.setattr(Connection, "recv_bytes", real)
            raise KeyboardInterrupt

        monkeypatch.setattr(Connection, "recv_bytes", interrupted)
        with pytest.raises(KeyboardInterrupt):
            dom.step(s, np.zeros((4, 1)), np.random.default_rng(0))
        assert dom._workers.closed and all(_reaped(p) for p in pids)
        again = rollout(dom, dom.policy(), theta, episodes=4, horizon=200,
                        rng=np.random.default_rng(1))  # fmt: skip
        assert np.array_equal(expected.returns, again.returns)
        assert np.array_equal(expected.score_sum, again.score_sum)
    finally:
        serial.close()
        dom.close()


def test_a_whole_episode_rollout_stops_the_workers_on_death_or_ctrl_c(mo_gym, monkeypatch):
    """The whole-episode path fails as the stepped one does: a dead worker is one line and
    stops the others, Ctrl-C in this process's slice kills them, and the next rollout starts
    new workers and is exact."""
    from mopg.domains.gym.workers import EnvWorkerError, _Slice

    theta = np.array([[0.0, 0.0, 3.0], [0.1, 0.0, 5.0], [0.0, 0.1, 2.0]])
    serial, dom = _domain(), _domain(workers=3)
    try:
        pol = serial.policy(variance="fixed")
        expected = deterministic_returns(serial, pol, theta, horizon=300,
                                         rng=np.random.default_rng(1))  # fmt: skip
        dom.reset(3, np.random.default_rng(0))
        first, second = dom._workers.pids
        os.kill(first, signal.SIGKILL)
        with pytest.raises(EnvWorkerError, match=r"worker 1 of 2 .* killed by signal 9") as info:
            deterministic_returns(dom, pol, theta, horizon=300, rng=np.random.default_rng(1))
        assert "\n" not in str(info.value) and _reaped(first) and _reaped(second)
        dom.reset(3, np.random.default_rng(0))
        pids = dom._workers.pids
        real = _Slice.rollout

        def interrupted(self, *args, **kwargs):
            monkeypatch.setattr(_Slice, "rollout", real)
            raise KeyboardInterrupt

        monkeypatch.setattr(_Slice, "rollout", interrupted)
        with pytest.raises(KeyboardInterrupt):
            deterministic_returns(dom, pol, theta, horizon=300, rng=np.random.default_rng(1))
        assert dom._workers.closed and all(_reaped(p) for p in pids)
        again = deterministic_returns(dom, pol, theta, horizon=300, rng=np.random.default_rng(1))
        assert _same(expected[0], again[0]) and expected[1] == again[1]
    finally:
        serial.close()
        dom.close()


def _pool_task(workers: object) -> tuple[int, list, list]:
    """In a pool's worker: the resolved worker count and a rollout's returns and scores."""
    dom = _domain(workers=workers)
    try:
        batch = rollout(dom, dom.policy(), np.array([[0.0, 0.0, 3.0, 0.0]]), episodes=3,
                        horizon=150, rng=np.random.default_rng(2))  # fmt: skip
        return int(dom.workers), batch.returns.tolist(), batch.score_sum.tolist()
    finally:
        dom.close()


def test_workers_start_in_the_process_pool_backend_and_in_daemonic_pools(mo_gym, capfd):
    """The local backend of ``mopg reproduce`` (its worker initialiser, which makes Ctrl-C the
    driver's) and a daemonic :mod:`multiprocessing` pool, whose workers cannot fork
    :mod:`multiprocessing` children; ``auto`` steps in-process there, with a note."""
    import multiprocessing

    from mopg.experiments.tables.backends import _Processes

    expected = _pool_task(1)
    backend = _Processes(1)
    try:
        handle = backend._pool.submit(_pool_task, 3)
        assert backend.result(handle) == (3, *expected[1:])
        assert backend.result(backend._pool.submit(_pool_task, "auto")) == expected
    finally:
        backend.close([], abort=False)
    assert "workers=auto in a process pool worker steps its environments in-process" in (
        capfd.readouterr().err
    )
    with multiprocessing.get_context("fork").Pool(1) as pool:  # daemonic workers
        assert pool.apply(_pool_task, (2,)) == (2, *expected[1:])


@pytest.mark.ray
def test_workers_start_in_a_ray_task(mo_gym):
    ray = pytest.importorskip("ray")
    expected = _pool_task(1)

    def in_ray(workers: object) -> tuple[int, list, list]:  # pickled by value, like a closure
        from mopg.domains.gym import make_gym_domain

        dom = make_gym_domain(MC, workers=workers)
        try:
            batch = rollout(dom, dom.policy(), np.array([[0.0, 0.0, 3.0, 0.0]]), episodes=3,
                            horizon=150, rng=np.random.default_rng(2))  # fmt: skip
            return int(dom.workers), batch.returns.tolist(), batch.score_sum.tolist()
        finally:
            dom.close()

    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(in_ray)
        assert ray.get(task.remote(2)) == (2, *expected[1:])
        assert ray.get(task.remote("auto")) == expected
    finally:
        ray.shutdown()
