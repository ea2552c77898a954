"""Processes that step a gym domain's environments in parallel (:class:`EnvWorkers`, the
domain option ``workers``; docs/methods.md §15).

With ``workers = W`` the environments of the domain's pool are split into ``W`` slices,
environment ``i`` in slice ``i mod W``: slices ``0 … W − 2`` live in ``W − 1`` worker processes,
the last slice in the run's own process, which steps it while the workers step theirs. Every
slice makes and steps its environments exactly as the in-process pool does
(:func:`~mopg.domains.gym.envs._make_env`, the same seeds, the same actions), so the numbers do
not depend on ``W``: the run's process draws every reset seed and every action (the policy's
noise) and sends each worker its slice, one message per worker per call (raw bytes over a socket
pair), and gets back the observations, rewards and ``done`` flags of the slice in one message.
A process that has just answered polls its socket for :data:`SPIN_SECONDS` before it blocks: the
next message usually comes sooner, and a core woken from sleep runs slower for a while.

Deterministic controllers (the mean actions of a linear policy: parameter exploration's episodes,
deterministic evaluation) need no draw after the reset seeds, so :meth:`EnvWorkers.rollout` runs
their episodes whole in the slices, one message each way per slice: slice ``w`` takes the ``w``-th
contiguous block of controllers (every episode of a controller in one slice), computes their
actions step by step with the operations of the run's process (:func:`~mopg.estimators.rollout`
with the domain's ``step``: the features, one product per controller, the clipping, the cast) on
the same operands (the observation statistics change only between rollouts, so a copy of them is
what the features use), and sends back the returns, the steps taken and, when the statistics
record, every observation, which the run's process puts in the stepped loop's order. The slices
then never wait for each other or for the policy's arithmetic between steps.

The workers are ``python -c`` subprocesses (not :mod:`multiprocessing` children), so a worker of
a process pool (daemonic or not) or a Ray task can start them, and no ``__main__`` guard is
needed. They start at the first reset, ignore Ctrl-C (the run's process handles it), exit when
closed, when their socket reaches EOF or when their parent dies, and are reaped by
:meth:`EnvWorkers.close` (also called when the object is garbage-collected and at exit). An
error in a worker is raised as one line (:class:`EnvWorkerError`), and every worker is stopped;
an exchange interrupted (Ctrl-C) or failed in the run's own slice kills them, since their replies
are then unread.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from mopg.domains.gym.envs import _import_gym, _make_env, _one_line
from mopg.policies import LinearGaussianPolicy

# message kinds (first byte); replies start with _OK or _ERROR
_INIT, _RESET, _STEP, _ROLLOUT, _RELEASE, _QUIT = b"I", b"R", b"S", b"D", b"C", b"Q"
_OK, _ERROR = b"O", b"E"
#: Seconds a closing worker gets to exit before it is killed.
CLOSE_TIMEOUT = 5.0
#: Seconds a process polls for the next message before it blocks.
SPIN_SECONDS = 1e-3


class EnvWorkerError(RuntimeError):
    """An environment worker failed or died; the message says which and why (one line)."""


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def in_pool_worker() -> str | None:
    """What kind of pool this process is a worker of (``"process pool"``, ``"Ray"``), else
    ``None``: there ``workers="auto"`` steps in-process rather than multiply the pool's
    processes by the cores."""
    if multiprocessing.parent_process() is not None:
        return "process pool"
    ray = sys.modules.get("ray")
    if ray is not None:
        try:
            worker = ray._private.worker.global_worker
            if worker.mode == ray._private.worker.WORKER_MODE:
                return "Ray"
        except Exception:  # an unexpected Ray version: not a Ray worker as far as we know
            pass
    return None


# ------------------------------------------------------------------------------ the parent side
class EnvWorkers:
    """The environments of one gym domain in ``count`` slices: ``count − 1`` worker processes
    and this process's own (module docstring).

    ``spec`` describes the environments (``env_id``, ``kwargs`` of ``mo_gymnasium.make``,
    ``state_dim``, ``q``, ``action_dim``, ``action_dtype``); ``label`` names the domain in errors.
    :meth:`reset` and :meth:`step` mirror :meth:`GymDomain.reset` / :meth:`GymDomain.step
    <mopg.domains.gym.GymDomain.step>` for the whole batch."""

    def __init__(self, count: int, spec: dict[str, Any], label: str) -> None:
        self.count = int(count)
        self.label = label
        self._state_dim = int(spec["state_dim"])
        self._q = int(spec["q"])
        self._procs: list[subprocess.Popen] = []
        self._conns: list[Connection] = []
        self._n = 0
        self._live = np.zeros(self.count, dtype=int)  # running episodes per slice
        self.closed = False
        self.owner = os.getpid()  # a forked copy of this object must leave the workers alone
        self._finalizer = weakref.finalize(
            self, _stop, self._procs, self._conns, CLOSE_TIMEOUT, self.owner
        )
        self._local = _Slice(spec)  # the last slice, stepped here
        try:
            self._start(spec)
        except BaseException:
            self.close(kill=True)
            raise

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids (``count − 1`` of them)."""
        return [p.pid for p in self._procs]

    @property
    def usable(self) -> bool:
        """Open, and this process's (not a forked copy's)."""
        return not self.closed and self.owner == os.getpid()

    def _start(self, spec: dict[str, Any]) -> None:
        root = str(Path(__file__).resolve().parents[3])  # the directory holding the mopg package
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (root, env.get("PYTHONPATH", "")) if p
        )  # the parent's mopg, whatever the child's sys.path
        for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(key, "1")  # one core per worker
        code = "import sys; from mopg.domains.gym.workers import serve; serve(int(sys.argv[1]))"
        for _ in range(self.count - 1):
            ours, theirs = socket.socketpair()
            try:
                proc = subprocess.Popen(
                    [sys.executable, "-c", code, str(theirs.fileno()), str(os.getpid())],
                    pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=2, env=env,
                    close_fds=True,
                )  # fmt: skip
            finally:
                theirs.close()
            self._procs.append(proc)
            self._conns.append(Connection(ours.detach()))
        init = _INIT + pickle.dumps(spec)
        self._exchange(dict.fromkeys(range(self.count - 1), init))  # every worker is ready

    # ---------------------------------------------------------------------------- exchanges
    def _exchange(
        self, messages: dict[int, bytes], local: Callable[[], None] | None = None
    ) -> dict[int, bytes]:
        """Send each worker its message, run ``local`` (this process's slice), then read every
        reply; any failure (or Ctrl-C) stops every worker before it propagates."""
        if not self.usable:
            raise EnvWorkerError(f"{self.label}: the environment workers are closed (or belong "
                                 f"to process {self.owner}); reset the domain")  # fmt: skip
        replies: dict[int, bytes] = {}
        try:
            for w, msg in messages.items():
                self._conns[w].send_bytes(msg)
            if local is not None:
                try:
                    local()
                except BaseException:  # this process's slice failed (or Ctrl-C): as in-process
                    self.close(kill=True)
                    raise
            for w in messages:
                replies[w] = _receive(self._conns[w])
        except (EOFError, OSError) as exc:
            if self.closed:
                raise
            time.sleep(0.05)  # let a dying worker's exit status arrive
            dead = [w for w, p in enumerate(self._procs) if p.poll() is not None]
            why = self._death(dead[0] if dead else next(w for w in messages if w not in replies))
            self.close(kill=True)
            raise EnvWorkerError(why) from exc
        except BaseException:  # Ctrl-C mid-exchange: the unread replies make the pool unusable
            if not self.closed:
                self.close(kill=True)
            raise
        for w, reply in replies.items():
            if reply[:1] != _OK:
                text = reply[1:].decode(errors="replace")
                self.close()
                raise EnvWorkerError(f"{self.label}: environment worker {w + 1} of "
                                     f"{self.count - 1}: {text}")  # fmt: skip
        return replies

    def _death(self, w: int) -> str:
        proc = self._procs[w]
        try:
            code = proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        how = ("lost its connection" if code is None else
               f"was killed by signal {-code}" if code < 0 else f"exited with code {code}")  # fmt: skip
        return (f"{self.label}: environment worker {w + 1} of {self.count - 1} (pid {proc.pid}) "
                f"{how} (killed, out of memory, or its error is printed above)")  # fmt: skip

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Reset environment ``i`` with ``seeds[i]`` (each slice its own; the slices grow as
        needed); the observations ``(n, state_dim)``."""
        seeds = np.asarray(seeds, dtype=np.int64)
        n, W = len(seeds), self.count
        obs = np.empty((n, self._state_dim))
        msgs = {w: _RESET + seeds[w::W].tobytes() for w in range(W - 1) if len(seeds[w::W])}

        def local() -> None:
            obs[W - 1 :: W] = self._local.reset(seeds[W - 1 :: W])

        replies = self._exchange(msgs, local)
        for w, reply in replies.items():
            obs[w::W] = np.frombuffer(reply, dtype=np.float64, offset=1).reshape(
                -1, self._state_dim
            )
        self._n = n
        self._live = np.array([len(seeds[w::W]) for w in range(W)])
        return obs

    def step(self, a: np.ndarray, obs: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Step every running episode with its row of ``a[n, action_dim]`` (in the action
        space's dtype): ``obs`` and ``done`` are updated in place; the rewards ``r[n, q]``."""
        n, sd, q, W = self._n, self._state_dim, self._q, self.count
        r = np.zeros((n, q))
        msgs = {w: _STEP + a[w::W].tobytes() for w in range(W - 1) if self._live[w]}

        def local() -> None:
            if self._live[W - 1]:
                o, rw, d = self._local.step(a[W - 1 :: W])
                obs[W - 1 :: W], r[W - 1 :: W], done[W - 1 :: W] = o, rw, d
                self._live[W - 1] = len(d) - int(np.count_nonzero(d))

        replies = self._exchange(msgs, local)
        for w, reply in replies.items():
            k = len(range(w, n, W))
            buf = np.frombuffer(reply, dtype=np.uint8, offset=1)
            obs[w::W] = buf[: 8 * k * sd].view(np.float64).reshape(k, sd)
            r[w::W] = buf[8 * k * sd : 8 * k * (sd + q)].view(np.float64).reshape(k, q)
            d = buf[8 * k * (sd + q) :].view(np.bool_)
            done[w::W] = d
            self._live[w] = k - int(np.count_nonzero(d))
        return r

    def rollout(
        self, seeds: np.ndarray, theta: np.ndarray, episodes: int, job: dict[str, Any]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Whole episodes of the deterministic controllers ``theta[P, d]``, ``episodes`` each,
        environment ``i = p·episodes + e`` reset with ``seeds[i]``; ``job`` holds the rest of
        :meth:`_Slice.rollout`'s arguments. Slice ``w`` runs the ``w``-th contiguous block of
        controllers (the last, this process's, the smallest). The returns ``R[n, q]``, the steps
        of each episode ``len[n]`` and, with ``job["observations"]``, every observation in the
        order the stepped loop records them (:func:`_loop_order`), else ``None``."""
        P, N, W, q, sd = len(theta), int(episodes), self.count, self._q, self._state_dim
        cuts = np.cumsum([0] + [P // W + (w < P % W) for w in range(W)])

        def args(w: int) -> dict[str, Any]:
            p0, p1 = int(cuts[w]), int(cuts[w + 1])
            return {**job, "seeds": seeds[p0 * N : p1 * N], "theta": theta[p0:p1], "episodes": N}

        parts: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}
        msgs = {w: _ROLLOUT + pickle.dumps(args(w)) for w in range(W - 1) if cuts[w + 1] > cuts[w]}

        def local() -> None:
            if cuts[W] > cuts[W - 1]:
                parts[W - 1] = self._local.rollout(**args(W - 1))

        self._n = 0  # the slices' environments are left mid-batch: a step needs a new reset
        self._live[:] = 0
        replies = self._exchange(msgs, local)
        for w, reply in replies.items():
            k = int(cuts[w + 1] - cuts[w]) * N
            buf = np.frombuffer(reply, dtype=np.uint8, offset=1)
            R = buf[: 8 * k * q].view(np.float64).reshape(k, q)
            lens = buf[8 * k * q : 8 * k * (q + 1)].view(np.int64)
            obs = buf[8 * k * (q + 1) :].view(np.float64).reshape(-1, sd)
            parts[w] = (R, lens, obs if job["observations"] else None)
        blocks = [parts[w] for w in sorted(parts)]  # in the order of the environments
        R = np.concatenate([b[0] for b in blocks])
        lens = np.concatenate([b[1] for b in blocks])
        if not job["observations"]:
            return R, lens, None
        seen = [b[2] for b in blocks if b[2] is not None]
        return R, lens, _loop_order(seen, [b[1] for b in blocks])

    def release(self) -> None:
        """Close every slice's environments (a later :meth:`reset` makes new ones); the
        processes stay."""
        self._exchange(dict.fromkeys(range(self.count - 1), _RELEASE), self._local.release)
        self._n = 0
        self._live[:] = 0

    def close(self, *, kill: bool = False) -> None:
        """Stop the workers and reap them (``kill``: at once, without waiting for them); close
        this process's slice."""
        self.closed = True
        self._finalizer.detach()
        _stop(self._procs, self._conns, 0.0 if kill else CLOSE_TIMEOUT, self.owner)
        if self.owner == os.getpid():
            self._local.release()


def _loop_order(observations: list[np.ndarray], lens: list[np.ndarray]) -> np.ndarray:
    """The observations of consecutive blocks of environments, each block's as
    :meth:`_Slice.rollout` returns them (the reset's, then those after each step, environments in
    order within a step) with its episodes' lengths ``lens``, in the stepped loop's order: the
    reset's of every environment, then step by step those of the environments stepped."""
    levels = []  # 0: the reset, t + 1: after step t; a block holds #(len >= level) of each
    for L in lens:
        counts = (L[:, None] >= np.arange(int(L.max()) + 1)).sum(0)
        levels.append(np.repeat(np.arange(len(counts)), counts))
    order = np.argsort(np.concatenate(levels), kind="stable")  # within a level: block order
    return np.concatenate(observations)[order]


def _receive(conn: Connection) -> bytes:
    """The next message on ``conn``: polled for :data:`SPIN_SECONDS` (yielding the core to any
    process that wants it), then waited for."""
    deadline = time.perf_counter() + SPIN_SECONDS
    while not conn.poll(0) and time.perf_counter() < deadline:
        os.sched_yield()
    return conn.recv_bytes()


def _stop(
    procs: list[subprocess.Popen], conns: list[Connection], timeout: float, owner: int
) -> None:
    """Ask the workers to quit (or kill them when ``timeout`` is 0), then reap every one; in a
    process other than their ``owner`` (a fork), only forget them."""
    if os.getpid() != owner:
        procs.clear()
        conns.clear()
        return
    for conn in conns:
        if timeout > 0:
            try:
                conn.send_bytes(_QUIT)
            except (OSError, ValueError):
                pass
        try:
            conn.close()
        except OSError:
            pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        if timeout <= 0 and proc.poll() is None:
            proc.kill()
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    procs.clear()
    conns.clear()


# ------------------------------------------------------------------------------ the worker side
def _watch_parent(parent: int) -> None:
    """Exit when the parent process is gone (its socket may stay open in a forked sibling)."""

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="mopg-parent-watch", daemon=True).start()


class _Slice:
    """One slice's environments: made, reset and stepped as the in-process pool does."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self._gym = _import_gym()
        self.env_id = spec["env_id"]
        self.kwargs = dict(spec["kwargs"])
        self.sd, self.q = int(spec["state_dim"]), int(spec["q"])
        self.ad = int(spec["action_dim"])
        self.dtype = np.dtype(spec["action_dtype"])
        self.pool: list[Any] = []
        self.obs = np.empty((0, self.sd))
        self.done = np.zeros(0, dtype=bool)

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Reset the first ``len(seeds)`` environments (made when missing): their states."""
        k = len(seeds)
        while len(self.pool) < k:
            self.pool.append(_make_env(*self._gym, self.env_id, self.kwargs))
        obs = np.empty((k, self.sd))
        for i in range(k):
            obs[i] = np.asarray(self.pool[i].reset(seed=int(seeds[i]))[0], dtype=float).reshape(
                self.sd
            )
        self.obs, self.done = obs, np.zeros(k, dtype=bool)
        return obs

    def step(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the running episodes with their rows of ``a[k, action_dim]``: ``(s', r, done)``
        of the slice (a finished episode keeps its state, reward 0)."""
        obs, done, pool, sd = self.obs, self.done, self.pool, self.sd
        r = np.zeros((len(done), self.q))
        for i in np.flatnonzero(~done).tolist():
            o, ri, term, trunc, _ = pool[i].step(a[i])
            obs[i] = np.asarray(o, dtype=float).reshape(sd)
            r[i] = ri
            if term or trunc:
                done[i] = True
        return obs, r, done

    def rollout(
        self,
        seeds: np.ndarray,
        theta: np.ndarray,
        episodes: int,
        horizon: int,
        omega: np.ndarray,
        features: Callable[[np.ndarray], np.ndarray] | None,
        policy: LinearGaussianPolicy,
        clip: tuple[np.ndarray, np.ndarray] | None,
        observations: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Whole episodes of the deterministic controllers ``theta[k / episodes, d]`` (the mean
        actions of ``policy`` on ``features``), ``episodes`` each, environment ``i`` reset with
        ``seeds[i]``, at most ``horizon`` steps: the returns ``R[k, q] = Σ_t ω_t r_t``, the
        steps of each episode and, with ``observations``, every observation (the reset's, then
        those after each step of the environments stepped, in order).

        The numbers of the stepped loop bit for bit: each step computes the actions of every
        controller with a running episode with the run's process's operations on the same
        operands (``features`` of the states ``[controllers, episodes, state_dim]``,
        :meth:`~mopg.policies.LinearGaussianPolicy.action_mean` of the controllers' rows, one
        product per controller, then the clipping to ``clip`` and the cast), steps the running
        episodes as :meth:`step` does and adds ``r · ω_t`` to their returns."""
        obs = self.reset(seeds)
        done, pool, sd, N = self.done, self.pool, self.sd, int(episodes)
        theta = np.ascontiguousarray(theta, dtype=float)
        R = np.zeros((len(seeds), self.q))
        lens = np.zeros(len(seeds), dtype=np.int64)  # set as each episode ends
        seen = [obs.copy()] if observations else None
        within = np.arange(N)
        t = -1
        for t in range(int(horizon)):
            live = np.flatnonzero(~done)
            if not len(live):
                break
            # every episode of a controller with a running one (the product is per controller)
            ctrl = live if N == 1 else np.unique(live // N)
            envs = live if N == 1 else (ctrl[:, None] * N + within).reshape(-1)
            s = obs[envs].reshape(len(ctrl), N, sd)
            phi = s if features is None else features(s)
            a = np.asarray(policy.action_mean(theta[ctrl], phi), dtype=float)
            a = a.reshape(len(envs), self.ad)
            if clip is not None:
                a = np.clip(a, clip[0], clip[1])
            a = a.astype(self.dtype)
            if N > 1:
                a = a[np.searchsorted(envs, live)]  # the running episodes' rows
            r = np.zeros((len(live), self.q))
            for j, i in enumerate(live.tolist()):
                o, ri, term, trunc, _ = pool[i].step(a[j])
                if type(o) is np.ndarray and o.shape == (sd,):
                    obs[i] = o  # the cast of np.asarray(o, dtype=float), without its calls
                else:
                    obs[i] = np.asarray(o, dtype=float).reshape(sd)
                r[j] = ri
                if term or trunc:
                    done[i] = True
                    lens[i] = t + 1
            R[live] += r * omega[t]
            if seen is not None:
                seen.append(obs[live])
        lens[~done] = t + 1  # the episodes that ran to the horizon
        return R, lens, None if seen is None else np.concatenate(seen)

    def release(self) -> None:
        """Close the environments."""
        for env in self.pool:
            env.close()
        self.pool = []
        self.obs, self.done = np.empty((0, self.sd)), np.zeros(0, dtype=bool)


def _answer(sl: _Slice, kind: bytes, payload: memoryview) -> bytes:
    """The reply to one message of the parent."""
    if kind == _STEP:
        a = np.frombuffer(payload, dtype=sl.dtype).reshape(len(sl.done), sl.ad)
        obs, r, done = sl.step(a)
        return b"".join((_OK, obs.tobytes(), r.tobytes(), done.tobytes()))
    if kind == _ROLLOUT:
        R, lens, obs = sl.rollout(**pickle.loads(payload))
        return b"".join((_OK, R.tobytes(), lens.tobytes(), b"" if obs is None else obs.tobytes()))
    if kind == _RESET:
        return _OK + sl.reset(np.frombuffer(payload, dtype=np.int64)).tobytes()
    if kind == _RELEASE:
        sl.release()
        return _OK
    return _ERROR + f"unknown message {bytes(kind)!r}".encode()


def serve(fd: int) -> None:
    """The worker's loop (``python -c``): answer the parent's messages on the socket ``fd``
    until it says quit or goes away."""
    import warnings

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _watch_parent(int(sys.argv[2]) if len(sys.argv) > 2 else os.getppid())
    warnings.simplefilter("ignore")  # the parent has shown the environment's warnings once
    conn = Connection(fd)
    sl: _Slice | None = None
    while True:
        try:
            msg = _receive(conn)
        except (EOFError, OSError):
            break
        kind, payload = msg[:1], memoryview(msg)[1:]
        if kind == _QUIT:
            break
        try:
            if kind == _INIT:
                sl = _Slice(pickle.loads(payload))
                reply = _OK
            elif sl is None:
                reply = _ERROR + b"no environments yet (the first message must describe them)"
            else:
                reply = _answer(sl, kind, payload)
        except Exception as exc:
            reply = _ERROR + _one_line(f"{type(exc).__name__}: {exc}").encode()
        try:
            conn.send_bytes(reply)
        except OSError:
            break
    if sl is not None:
        try:
            sl.release()
        except Exception:
            pass
