"""One 3R catching trial closed over the wire: tracker samples in, joint commands out.

The kinematic loop of :mod:`catchsim_client.control.sim3r`, with the server in place of
the simulated world. Per 100 Hz control step ``k``, after the reply of step ``k``:

1. the new tracker samples are split into phase A (hand track, throw clock ``t >= 0``,
   up to the release) and flight (ball track after the release), the release being found
   in the samples themselves (:class:`ReleaseDetector`);
2. the strategy (``strategy(k, obs) -> Parabola | None``) predicts the flight, the catch
   point is chosen on it (:func:`~catchsim_client.control.catch_point.select_catch_point`)
   and one :func:`~catchsim_client.control.ik.ik_step` is taken from the measured joint
   angles;
3. the step's joint velocity ``(q_next - q) / dt`` is sent with step ``k + 1``.

The trial ends with the server's ``catch`` or ``floor`` event. Times are on the throw
clock: ``t = 0`` at the ``throw`` command.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from catchsim_client.client import Client
from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import select_catch_point
from catchsim_client.control.ik import ik_step
from catchsim_client.control.strategies import Observations, Strategy
from catchsim_client.predictors.parabola import Parabola

IDLE_STEPS = 5
"""Control steps before the throw: the tracker's 5-sample velocity fit of the hand then
spans the hand at rest at its wind-up pose, as the fit-velocity training data assume."""
MAX_STEPS = 400
"""Longest trial after the throw (4 s; phase A is at most 0.7 s and flights 1.2 s)."""
_EPS = 1e-9


@dataclass
class ReleaseDetector:
    """Finds the release in the tracker samples: the ball leaves the hand.

    In phase A the measured grip point and ball centre are the same true point, so their
    separation is noise only; after the release the hand stays at the release point and the
    ball flies on, so the separation grows at the ball's speed (5 to 7 cm per 10 ms). The
    detector fires once ``confirm`` consecutive samples have a separation above ``factor``
    times the median separation of the phase-A samples before them and above
    ``min_separation``, and puts the release
    at ``t - d / |v|`` for the last of them (d the separation, v the ball's fitted
    velocity): the separation extrapolated back to zero.

    Parameters
    ----------
    factor : float
        Threshold over the median separation. At 40 dB the median is 3 to 4 cm and single
        phase-A samples reach 3.3 times it (measured), hence 3.5 and two samples in a row.
    confirm : int
        Consecutive samples above the threshold.
    min_samples : int
        Phase-A samples needed before the detector may fire (for the median).
    min_separation : float, m
        Floor of the threshold. The SNR noise against each track's running variance
        (docs/tracker.md) is near zero while the hand rests and grows as it moves, so the
        median of the early samples understates the later ones; a ball flies 4 to 7 cm
        from the hand in the first 10 ms, and 40 dB of that noise is a few mm.
    """

    factor: float = 3.5
    confirm: int = 2
    min_samples: int = 10
    min_separation: float = 0.02
    separations: list[float] = field(default_factory=list)
    pending: list[float] = field(default_factory=list)
    release_time: float | None = None
    detected_at: float | None = None

    def found(self) -> tuple[float, float] | None:
        """``(release_time, detected_at)`` (s, throw clock) once the release is found."""
        if self.release_time is None or self.detected_at is None:
            return None
        return self.release_time, self.detected_at

    def _threshold(self) -> float:
        """Separation (m) a sample needs to count towards the release."""
        return max(self.factor * float(np.median(self.separations)), self.min_separation)

    def add(self, t: float, sample: dict[str, Any]) -> None:
        """Feed one sample at throw-clock time ``t`` (s); a no-op once the release is found."""
        if self.release_time is not None or t < -_EPS:
            return
        if not (sample["hand_valid"] and sample["ball_valid"]):
            return
        d = float(np.linalg.norm(np.subtract(sample["ball"], sample["hand"])))
        enough = len(self.separations) >= self.min_samples
        if enough and d > self._threshold():
            self.pending.append(d)
            velocity = sample["ball_velocity"]
            if len(self.pending) >= self.confirm and velocity is not None:
                speed = float(np.linalg.norm(velocity))
                self.detected_at = t
                self.release_time = t - d / speed if speed > 0 else t
            return
        # outliers that were not confirmed are phase-A noise and belong to the noise scale
        self.separations.extend([*self.pending, d])
        self.pending.clear()


@dataclass
class TrialLog:
    """What the client saw and did in one trial (throw clock, s).

    Attributes
    ----------
    seed : int
        Reset seed (throws and tracker noise).
    throw_seed : int
        Seed of the throw (``throw_from_seed``), from the ``throw`` reply.
    inside_aim : bool
        The throw was aimed inside the scene's aim sphere (the arm's workspace).
    outcome : str
        ``catch``, ``floor`` or ``timeout``.
    event_time : float, s
        Time of the outcome event (NaN on timeout).
    event_distance : float, m
        Ball to catch-zone distance the server reported with it.
    event_position : ndarray, shape (3,), m
        Ball centre at the outcome event (NaN on timeout).
    release_time : float, s
        The server's ``release`` event (for evaluation only; the loop never reads it).
    detected_release : float, s
        Release time estimated from the samples (NaN if never found).
    detected_at : float, s
        Sample time at which the detector fired.
    start_time : float, s
        First step at which the arm was commanded to move (NaN if never).
    truth : Parabola
        True flight (``get_ground_truth``).
    t : ndarray, shape (K,), s
        Step times at which commands were computed.
    q : ndarray, shape (K, n_joints), rad
        Measured joint angles at ``t``.
    qdot : ndarray, shape (K, n_joints), rad/s
        Joint velocities commanded for the step after ``t``.
    ball : ndarray, shape (F, 3), m
        Measured ball positions of the flight samples.
    ball_t : ndarray, shape (F,), s
    missing : int
        Samples from the throw on in which the tracked object (the hand until the
        detected release, the ball after) was not seen.
    wire_s, compute_s : float, s
        Wall time in ``step`` calls and in the strategy, catch point and IK.
    """

    seed: int
    throw_seed: int
    inside_aim: bool = False
    outcome: str = "timeout"
    event_time: float = float("nan")
    event_distance: float = float("nan")
    event_position: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    release_time: float = float("nan")
    detected_release: float = float("nan")
    detected_at: float = float("nan")
    start_time: float = float("nan")
    truth: Parabola | None = None
    t: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    q: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    qdot: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    ball: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    ball_t: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    missing: int = 0
    wire_s: float = 0.0
    compute_s: float = 0.0

    @property
    def success(self) -> bool:
        """The server reported a catch."""
        return self.outcome == "catch"


class SampleBook:
    """The tracker samples of one throw, split at the detected release.

    Parameters
    ----------
    t_start : float, s
        Simulation time of the throw (throw clock zero).
    detector : ReleaseDetector, optional
        A fresh detector with other settings than the default (for another camera rate).
    """

    def __init__(self, t_start: float, detector: ReleaseDetector | None = None) -> None:
        self.t_start = t_start
        self.detector = ReleaseDetector() if detector is None else detector
        self._samples: list[tuple[float, dict[str, Any]]] = []

    def add(self, samples: Sequence[dict[str, Any]]) -> None:
        """Take the samples of one ``step`` reply (older ones and idle ones are kept out)."""
        for s in samples:
            t = s["time"] - self.t_start
            if t < -_EPS:
                continue
            self._samples.append((t, s))
            self.detector.add(t, s)

    def __len__(self) -> int:
        """Samples kept so far (from the throw on)."""
        return len(self._samples)

    def missing(self) -> int:
        """Samples in which the tracked object (hand, then ball) was not seen."""
        release = self.detector.release_time
        return sum(
            not s["hand_valid"] if release is None or t <= release else not s["ball_valid"]
            for t, s in self._samples
        )

    def observations(self, t: float, truth: Parabola) -> Observations:
        """Phase-A hand states and flight ball positions seen by ``t``, as strategies take them.

        Before the release is detected every sample is phase A. A sample counts as flight
        when it lies after the estimated release; one taken just before the true release
        but counted as flight costs the fit nearly nothing, since the ball in the hand moves
        on the same C1 track with zero acceleration at the release.
        """
        release = self.detector.release_time
        phase_a, phase_a_t, flight, flight_t = [], [], [], []
        for ts, s in self._samples:
            if release is None or ts <= release:
                if s["hand_valid"] and s["hand_velocity"] is not None:
                    phase_a.append([*s["hand"], *s["hand_velocity"]])
                    phase_a_t.append(ts)
            elif s["ball_valid"]:
                flight.append(s["ball"])
                flight_t.append(ts)
        return Observations(
            t=t,
            phase_a=np.array(phase_a, dtype=float).reshape(-1, 6),
            phase_a_t=np.array(phase_a_t, dtype=float),
            flight=np.array(flight, dtype=float).reshape(-1, 3),
            flight_t=np.array(flight_t, dtype=float),
            truth=truth,
        )


def truth_from_ground_truth(gt: dict[str, Any], t_start: float) -> Parabola:
    """The true flight on the throw clock from a ``get_ground_truth`` reply."""
    throw = gt["throw"]
    return Parabola.from_release(
        throw["release_position"], throw["release_velocity"], gt["release_time"] - t_start
    )


@dataclass(frozen=True)
class ThrowStart:
    """A throw just started on the server (see :func:`start_throw`).

    Attributes
    ----------
    reply : dict
        The last ``step`` reply before the throw (joint positions, time).
    t_start : float, s
        Simulation time of the ``throw`` command: the throw clock's zero.
    truth : Parabola
        The true flight on the throw clock (``get_ground_truth``).
    throw_seed : int
    inside_aim : bool
    """

    reply: dict[str, Any]
    t_start: float
    truth: Parabola
    throw_seed: int
    inside_aim: bool


def start_throw(client: Client, seed: int, idle_steps: int = IDLE_STEPS) -> ThrowStart:
    """``reset {seed}``, ``start``, ``idle_steps`` steps at rest, ``throw {}``, the truth.

    ``throw {}`` is the first throw of the reset seed's stream,
    ``throw_from_seed(throw_seed(seed, 0))``, whose wind-up pose the idle hand already
    holds, so the tracker's hand track has no jump at the throw. ``idle_steps`` should
    cover the tracker's velocity window, so its first phase-A velocities are fitted over
    the hand at rest (as the fit-velocity training data assume).
    """
    client.reset(seed=seed)
    client.start()
    reply = client.step(n=idle_steps)
    throw = client.call("throw")
    t_start = float(throw["start_time"])
    gt = client.call("get_ground_truth")
    return ThrowStart(
        reply=reply,
        t_start=t_start,
        truth=truth_from_ground_truth(gt, t_start),
        throw_seed=int(throw["seed"]),
        inside_aim=bool(gt["throw"]["inside_aim"]),
    )


def run_server_trial(
    client: Client,
    strategy: Strategy,
    seed: int,
    arm: Arm3R,
    qdot_max: float,
    tol: float,
    command: str = "velocity",
    dt: float = 0.01,
) -> TrialLog:
    """Play one throw on the server with ``strategy`` driving the arm.

    ``reset {seed}`` then ``throw {}``: the first throw of the seed's stream, which is
    ``throw_from_seed(throw_seed(seed, 0))`` and the throw whose wind-up pose the idle hand
    already holds, so the tracker's hand track has no jump at the throw.

    Parameters
    ----------
    client : Client
        Connected to a running ``catch_3r`` server in synchronous mode.
    strategy : Strategy
    seed : int
        Reset seed.
    arm : Arm3R
        The client's model of the served arm.
    qdot_max : float, rad/s
        Joint speed of the scaled IK step.
    tol : float, m
        IK stop distance.
    command : {"velocity", "position"}
        Send the IK step as joint velocity targets ``(q_next - q) / dt`` or as position
        targets ``q_next``.
    dt : float, s
        Control period of the server.

    Returns
    -------
    log : TrialLog
    """
    start = start_throw(client, seed)
    reply, t_start, truth = start.reply, start.t_start, start.truth
    log = TrialLog(seed=seed, throw_seed=start.throw_seed, inside_aim=start.inside_aim, truth=truth)
    book = SampleBook(t_start)
    q = np.asarray(reply["joints"]["positions"], dtype=float)
    target: NDArray[np.float64] | None = None
    times, qs, qdots = [], [], []
    t = float(reply["time"]) - t_start
    for k in range(MAX_STEPS):
        tic = time.perf_counter()
        prediction = strategy(k, book.observations(t, truth))
        if prediction is not None:
            catch_point = select_catch_point(arm, prediction, t, arm.forward(q))
            if catch_point is not None:
                target = catch_point.position
        q_next = q if target is None else ik_step(arm, q, target, dt, qdot_max, tol)
        qdot = (q_next - q) / dt
        if np.isnan(log.start_time) and np.any(qdot != 0.0):
            log.start_time = t
        times.append(t)
        qs.append(q)
        qdots.append(qdot)
        toc = time.perf_counter()
        if command == "velocity":
            reply = client.step(velocities=qdot)
        else:
            reply = client.step(positions=q_next)
        log.compute_s += toc - tic
        log.wire_s += time.perf_counter() - toc
        book.add(reply["tracker"])
        q = np.asarray(reply["joints"]["positions"], dtype=float)
        t = float(reply["time"]) - t_start
        if record_events(log, reply["events"], t_start):
            break
    log.t, log.q, log.qdot = np.array(times), np.array(qs), np.array(qdots)
    record_perception(log, book, t, truth)
    return log


def record_perception(log: TrialLog, book: SampleBook, t: float, truth: Parabola) -> None:
    """Put what the tracker delivered by throw time ``t`` (s) into ``log``: the flight
    samples, the count of missing ones, and when the release was detected."""
    flight = book.observations(t, truth)
    log.ball, log.ball_t = flight.flight, flight.flight_t
    log.missing = book.missing()
    found = book.detector.found()
    if found is not None:
        log.detected_release, log.detected_at = found


def record_events(log: TrialLog, events: Sequence[dict[str, Any]], t_start: float) -> bool:
    """Copy the step's events into ``log``; True once the throw has ended."""
    for event in events:
        t = float(event["time"]) - t_start
        if event["type"] == "release":
            log.release_time = t
        elif event["type"] in ("catch", "floor"):
            log.outcome, log.event_time = event["type"], t
            log.event_distance = float(event["distance"])
            log.event_position = np.asarray(event["position"], dtype=float)
            return True
    return False


class ServerTrial(NamedTuple):
    """One trial of the 3R study: ``method`` on the throw of reset seed ``seed``."""

    method: str
    seed: int


@dataclass
class ServerTrialWorker:
    """The 3R study on one server (a :data:`~catchsim_client.experiments.shards.TrialWorker`).

    Parameters
    ----------
    methods : dict of str to Strategy
        Stateless: a trial's result depends on its method and seed only.
    qdot_max : float, rad/s
    command : {"velocity", "position"}
    """

    methods: dict[str, Strategy]
    qdot_max: float
    command: str = "velocity"

    @contextmanager
    def __call__(self, client: Client) -> Iterator[Callable[[ServerTrial], TrialLog]]:
        from catchsim_client.control.ik import STOP_TOLERANCE

        arm = Arm3R()
        client.set_synchronous(True)
        dt = float(client.info()["control_dt"])

        def run(trial: ServerTrial) -> TrialLog:
            strategy = self.methods[trial.method]
            return run_server_trial(
                client, strategy, trial.seed, arm, self.qdot_max, STOP_TOLERANCE, self.command, dt
            )

        yield run
        client.stop()
