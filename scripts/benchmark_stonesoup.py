#!/usr/bin/env python3
"""A peer, side by side: Stone Soup's tracker on the very echoes uavtrack's many-target tracker had.

    benchmark_stonesoup.py [--seeds 5] [--steps 300] [--association gnn jpda] [--transition scenario|cv]
                           [--json OUT]

Stone Soup is a comparison peer only (``pip install -e '.[compare]'``), never a dependency of src/.
Per association and seed 0..S-1: ``simulate_multi`` (M = 3 targets, N = 4 UAVs in the default formation,
Pd 0.9, Poisson 2 false echoes per UAV per step uniform over the scenario's delay/Doppler window, priors,
controller osa); then the same echoes, replayed: ``EchoSensor(scenario, i, seed)`` fed the recorded truth
and the flown UAV positions and velocities ``V (cos h, sin h)`` step by step in the run's order (its
streams draw what the run's drew; the echo counts are checked against ``MultiRun.echo_counts``). Stone
Soup then tracks them open loop (it does not fly the UAVs: they fly for uavtrack's tracks):

- state ``[x, vx, y, vy]`` (Stone Soup's order); per receiver a ``BistaticDelayDoppler`` model
  (``NonLinearGaussianMeasurement``: ``tau = |p| + |p - p_i|``, ``f = v.p/|p| + (v - u_i).(p - p_i)/|p - p_i|``,
  its analytic Jacobian, ``R = diag(s_tau^2, s_f^2)``), the receiver's position and velocity of that step
  being the model's; each detection carries its UAV's model;
- transition ``CombinedLinearGaussianTransitionModel`` of one ``[position, velocity]`` model per axis:
  ``--transition scenario`` (default) the scenario's own ``Q = diag(Q_diag)`` per step (the 1-D models
  ``F = [[1, dt], [0, 1]]``, ``Q = diag(q_pos, q_vel) dt / step``), the same prediction as uavtrack's.
  Stone Soup's ``ConstantVelocity(q)`` cannot carry it: its ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` ties
  the position variance to the velocity's (q/3 at dt = 1, and correlated) where the scenario has
  independent 10 m^2 and 3 m^2/s^2; ``--transition cv`` runs ``ConstantVelocity(q = Q_vel / dt)`` instead
  (the velocity noise matched, the position's 1 m^2 instead of 10);
- ``ExtendedKalmanPredictor`` / ``ExtendedKalmanUpdater``; gnn: ``DistanceHypothesiser`` (Mahalanobis,
  missed distance ``sqrt(chi2_2(gate probability))``, uavtrack's gate) with ``GNNWith2DAssignment``; jpda:
  ``PDAHypothesiser`` (uavtrack's Pd, clutter density and gate probability) with ``JPDA``, each track's
  posterior the moment-matched mixture of its hypotheses (``gm_reduce_single``);
- each UAV a sensor: a step's detections are processed UAV after UAV, UAV i's associated and updated at
  the state after UAV i - 1's (the first predicts from the last step; the others predict over dt = 0,
  no motion and no noise), so the step's update is sequential where uavtrack's is one joint
  association of every UAV's echoes and one batch EKF update per track;
- tracks: target j's from uavtrack's own prior (``tracker.prior_estimate``) at its appear step, deleted
  after ``tracker.delete_misses`` steps without a detection (``UpdateTimeStepsDeleter``), no births.

Figures per seed and as medians over seeds: GOSPA (``ospa.gospa_series`` on both, the scenario's cut-off
and order, steps 1..T, time-averaged), the known-association bank's GOSPA (the best on these echoes), the
targets tracked (``ospa.label_metrics``: the worst target's fraction of its evaluated steps followed by
its own track; targets matched at the last step), false tracks and swaps, and the time per step:
uavtrack's ``MultiRun.update_seconds`` (association, updates and track management; its prediction is in
the plan) against Stone Soup's predict + associate + update + delete of a step (wall clock; the machine
may be shared: the 1-minute load average before and after is in the JSON).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

try:
    import stonesoup  # noqa: F401
except ImportError:
    print("benchmark_stonesoup needs Stone Soup (a comparison peer, not a dependency): "
          "pip install -e '.[compare]'", file=sys.stderr)
    sys.exit(2)

from stonesoup.base import Property  # noqa: E402
from stonesoup.dataassociator.neighbour import GNNWith2DAssignment  # noqa: E402
from stonesoup.dataassociator.probability import JPDA  # noqa: E402
from stonesoup.deleter.time import UpdateTimeStepsDeleter  # noqa: E402
from stonesoup.functions import gm_reduce_single  # noqa: E402
from stonesoup.hypothesiser.distance import DistanceHypothesiser  # noqa: E402
from stonesoup.hypothesiser.probability import PDAHypothesiser  # noqa: E402
from stonesoup.measures import Mahalanobis  # noqa: E402
from stonesoup.models.base import TimeVariantModel  # noqa: E402
from stonesoup.models.measurement.nonlinear import NonLinearGaussianMeasurement  # noqa: E402
from stonesoup.models.transition.linear import (  # noqa: E402
    CombinedLinearGaussianTransitionModel,
    ConstantVelocity,
    LinearGaussianTransitionModel,
)
from stonesoup.predictor.kalman import ExtendedKalmanPredictor  # noqa: E402
from stonesoup.types.array import CovarianceMatrix, StateVector, StateVectors  # noqa: E402
from stonesoup.types.detection import Detection  # noqa: E402
from stonesoup.types.state import GaussianState  # noqa: E402
from stonesoup.types.track import Track  # noqa: E402
from stonesoup.types.update import GaussianStateUpdate  # noqa: E402
from stonesoup.updater.kalman import ExtendedKalmanUpdater  # noqa: E402

from uavtrack_core import bistatic, ekf, gating  # noqa: E402
from uavtrack_core.angles import yaw_through_quaternion  # noqa: E402
from uavtrack_core.multitarget import ospa  # noqa: E402
from uavtrack_core.multitarget.echoes import EchoSensor  # noqa: E402
from uavtrack_core.multitarget.simulation import BURN_IN, simulate_multi, summary  # noqa: E402
from uavtrack_core.multitarget.tracker import prior_estimate  # noqa: E402
from uavtrack_core.scenario import load_scenario, with_formation, with_targets  # noqa: E402
from uavtrack_core.uav import heading_vector  # noqa: E402

#: uavtrack's state [x, y, vx, vy] to Stone Soup's [x, vx, y, vy] and back (the permutation is its own inverse)
ORDER = [0, 2, 1, 3]
EPOCH = datetime.datetime(2000, 1, 1)
TARGETS, UAVS = 3, 4
SETTINGS = {"measurement.detection_probability": 0.9, "measurement.clutter_rate": 2.0}


class BistaticDelayDoppler(NonLinearGaussianMeasurement):
    """One receiver's ``[tau, f]`` of a state ``[x, vx, y, vy]``; the transmitter at the origin.

    ``tau = r0 + ri``, ``f = v.e0 + (v - u_i).e_i`` with ``r0 = |p|``, ``ri = |p - p_i|``, ``e0``, ``e_i`` the
    unit vectors to the target from the transmitter and from the receiver.
    """

    receiver_position: np.ndarray = Property(doc="p_i [m], (2,)")
    receiver_velocity: np.ndarray = Property(doc="u_i [m/s], (2,)")

    @property
    def ndim_meas(self) -> int:
        return 2

    def _geometry(self, x):
        px, vx, py, vy = x[0], x[1], x[2], x[3]
        r0 = np.hypot(px, py)
        dx, dy = px - self.receiver_position[0], py - self.receiver_position[1]
        ri = np.hypot(dx, dy)
        return px, vx, py, vy, r0, dx / ri, dy / ri, ri

    def function(self, state, noise=False, **kwargs):
        x = np.asarray(state.state_vector, dtype=float)
        px, vx, py, vy, r0, ex, ey, ri = self._geometry(x)
        sx, sy = vx - self.receiver_velocity[0], vy - self.receiver_velocity[1]
        h = StateVectors(np.vstack([r0 + ri, (vx * px + vy * py) / r0 + sx * ex + sy * ey]))
        if isinstance(noise, bool) and noise:
            noise = self.rvs(num_samples=h.shape[1], **kwargs)
        elif isinstance(noise, bool):
            noise = 0
        h = h + noise
        return StateVector(h) if h.shape[1] == 1 else h

    def jacobian(self, state, **kwargs):
        """Rows ``[g_x, 0, g_y, 0]`` (delay) and ``[q_x, g_x, q_y, g_y]`` (Doppler): ``g = e0 + e_i``,
        ``q = (I - e0 e0^T) v / r0 + (I - e_i e_i^T)(v - u_i) / ri``."""
        x = np.asarray(state.state_vector, dtype=float)[:, 0]
        px, vx, py, vy, r0, ex, ey, ri = self._geometry(x)
        e0x, e0y = px / r0, py / r0
        ve = vx * e0x + vy * e0y
        sx, sy = vx - self.receiver_velocity[0], vy - self.receiver_velocity[1]
        se = sx * ex + sy * ey
        gx, gy = e0x + ex, e0y + ey
        qx = (vx - ve * e0x) / r0 + (sx - se * ex) / ri
        qy = (vy - ve * e0y) / r0 + (sy - se * ey) / ri
        return np.array([[gx, 0.0, gy, 0.0], [qx, gx, qy, gy]])


class StepNoiseAxis(LinearGaussianTransitionModel, TimeVariantModel):
    """One axis ``[position, velocity]``: ``F = [[1, dt], [0, 1]]``, ``Q = diag(q_pos, q_vel) |dt| / step``
    (the scenario's per-step Q at dt = step, none over dt = 0)."""

    position_variance: float = Property(doc="q_pos [m^2] per step")
    velocity_variance: float = Property(doc="q_vel [m^2/s^2] per step")
    step: float = Property(doc="the step length the variances are per [s]")

    @property
    def ndim_state(self) -> int:
        return 2

    def matrix(self, time_interval, **kwargs):
        return np.array([[1.0, time_interval.total_seconds()], [0.0, 1.0]])

    def covar(self, time_interval, **kwargs):
        scale = abs(time_interval.total_seconds()) / self.step
        return CovarianceMatrix(np.diag([self.position_variance, self.velocity_variance]) * scale)


def transition_model(scenario, kind: str):
    """Stone Soup's transition of x then y: the scenario's Q (``scenario``) or ``ConstantVelocity`` (``cv``)."""
    q = scenario.process_noise_diag
    if kind == "cv":
        return CombinedLinearGaussianTransitionModel([ConstantVelocity(float(q[2]) / scenario.dt),
                                                      ConstantVelocity(float(q[3]) / scenario.dt)])
    return CombinedLinearGaussianTransitionModel([StepNoiseAxis(float(q[0]), float(q[2]), scenario.dt),
                                                  StepNoiseAxis(float(q[1]), float(q[3]), scenario.dt)])


def check_models(scenario) -> None:
    """The Stone Soup models against uavtrack's on a state: h, H (bistatic) and one prediction (ekf)."""
    x = np.array([1200.0, -800.0, -14.0, 16.0])
    position, velocity = np.array([[250.0, 180.0]]), np.array([[6.0, 8.0]])
    model = BistaticDelayDoppler(ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2),
                                 receiver_position=position[0], receiver_velocity=velocity[0])
    h, big_h = bistatic.measure_and_jacobian(x, position, velocity)
    state = GaussianState(StateVector(x[ORDER]), np.eye(4))
    assert np.allclose(np.ravel(model.function(state)), h, rtol=1e-12, atol=1e-9), "h disagrees with bistatic"
    assert np.allclose(model.jacobian(state), big_h[:, ORDER], rtol=1e-12, atol=1e-12), "H disagrees"
    p = scenario.initial_covariance
    x1, p1 = ekf.predict(x, p, scenario.transition, scenario.process_noise)
    prior = GaussianState(StateVector(x[ORDER]), p[np.ix_(ORDER, ORDER)], timestamp=EPOCH)
    predicted = ExtendedKalmanPredictor(transition_model(scenario, "scenario")).predict(
        prior, timestamp=EPOCH + datetime.timedelta(seconds=scenario.dt))
    assert np.allclose(np.ravel(predicted.state_vector), x1[ORDER]), "prediction disagrees with ekf.predict"
    assert np.allclose(predicted.covar, p1[np.ix_(ORDER, ORDER)]), "predicted covariance disagrees"


def replay_echoes(scenario, run) -> list[list[np.ndarray]]:
    """The run's echoes per step (index 0: none) and UAV, (E, 2) each, drawn again from the run's streams."""
    n = scenario.n_uavs
    sensors = [EchoSensor(scenario, i, run.seed) for i in range(n)]
    echoes = [[np.empty((0, 2)) for _ in range(n)]]
    for k in range(1, run.steps + 1):
        velocities = scenario.uav_speed * heading_vector(run.uav_headings[k])
        step = [sensors[i].measure(run.uav_positions[k][i], velocities[i], run.truth_ids[k], run.truth_states[k])
                for i in range(n)]
        counts = np.array([len(e) for e in step])
        if not np.array_equal(counts, run.echo_counts[k]):
            raise SystemExit(f"seed {run.seed} step {k}: replayed echo counts {counts.tolist()} differ from the "
                             f"run's {np.asarray(run.echo_counts[k]).tolist()}: the replay is not the run's echoes")
        echoes.append([e.values for e in step])
    return echoes


def stonesoup_tracker(scenario, association: str, transition: str):
    """(associator, updater) of Stone Soup for ``association`` (gnn | jpda) with uavtrack's gate, Pd, clutter."""
    t = scenario.targets
    predictor = ExtendedKalmanPredictor(transition_model(scenario, transition))
    updater = ExtendedKalmanUpdater(measurement_model=None)
    if association == "jpda":
        hypothesiser = PDAHypothesiser(predictor, updater, clutter_spatial_density=t.clutter_density,
                                       prob_detect=t.detection_probability, prob_gate=t.gate_probability)
        return JPDA(hypothesiser), updater
    gate = math.sqrt(gating.gate_threshold(t.gate_probability))
    return GNNWith2DAssignment(DistanceHypothesiser(predictor, updater, Mahalanobis(), missed_distance=gate)), updater


def _update(tracks, associator, updater, association: str, detections, timestamp) -> None:
    """Associate one sensor's detections with ``tracks`` and append each track's posterior."""
    hypotheses = associator.associate(tracks, detections, timestamp)
    for track, hypothesis in hypotheses.items():
        if association == "gnn":
            track.append(updater.update(hypothesis) if hypothesis else hypothesis.prediction)
            continue
        posteriors = [updater.update(h) if h else h.prediction for h in hypothesis]
        means = StateVectors([s.state_vector for s in posteriors])
        covars = np.stack([s.covar for s in posteriors], axis=2)
        weights = np.array([float(h.probability) for h in hypothesis])
        mean, covar = gm_reduce_single(means, covars, weights)
        track.append(GaussianStateUpdate(mean, covar, hypothesis=hypothesis, timestamp=timestamp))


def run_stonesoup(scenario, run, echoes, association: str, transition: str) -> dict:
    """Stone Soup over the run's echoes: per step (0..T) the track ids and xy, and the seconds of steps 1..T."""
    t = scenario.targets
    associator, updater = stonesoup_tracker(scenario, association, transition)
    deleter = UpdateTimeStepsDeleter(time_steps_since_update=t.delete_misses)
    noise = np.diag([scenario.delay_variance, scenario.doppler_variance])
    live: dict[int, Track] = {}
    ids, xy, seconds = [], [], []

    def start(k: int, timestamp) -> None:
        for j in np.flatnonzero(t.appear_step == k).tolist():
            x0, p0 = prior_estimate(scenario, run.seed, j)
            live[j] = Track([GaussianState(StateVector(x0[ORDER]), p0[np.ix_(ORDER, ORDER)], timestamp=timestamp)])

    def record() -> None:
        ids.append(np.array(sorted(live), dtype=int))
        xy.append(np.array([np.ravel(live[j].state_vector)[[0, 2]] for j in sorted(live)]).reshape(-1, 2))

    start(0, EPOCH)
    record()
    for k in range(1, run.steps + 1):
        timestamp = EPOCH + datetime.timedelta(seconds=k * scenario.dt)
        started = time.perf_counter()
        start(k, timestamp)
        velocities = scenario.uav_speed * heading_vector([yaw_through_quaternion(h) for h in run.uav_headings[k]])
        for i, values in enumerate(echoes[k]):
            model = BistaticDelayDoppler(ndim_state=4, mapping=(0, 2), noise_covar=noise,
                                         receiver_position=run.uav_positions[k][i], receiver_velocity=velocities[i])
            detections = {Detection(StateVector(z), timestamp=timestamp, measurement_model=model) for z in values}
            _update(set(live.values()), associator, updater, association, detections, timestamp)
        gone = deleter.delete_tracks(set(live.values()))
        for j in [j for j, track in live.items() if track in gone]:
            del live[j]
        seconds.append(time.perf_counter() - started)
        record()
    return {"ids": ids, "xy": xy, "seconds": seconds}


def figures(scenario, run, ids, xy, seconds) -> dict:
    """GOSPA (steps 1..T, time-averaged), label metrics and time per step of one tracker's run (all confirmed)."""
    c, p = scenario.targets.ospa_cutoff, scenario.targets.ospa_order
    truth_xy = [s[:, :2] for s in run.truth_states]
    gospa = ospa.gospa_series(truth_xy[1:], xy[1:], c, p)
    confirmed = [np.ones(len(i), dtype=bool) for i in ids]
    labels = ospa.label_metrics(run.truth_ids, truth_xy, ids, xy, confirmed, c, burn_in=BURN_IN, order=p)
    last = ospa.gospa(truth_xy[-1], xy[-1], c, p)
    return {"gospa_mean": float(np.mean(gospa)), "targets_tracked_fraction": labels.worst_tracked_fraction,
            "targets_at_end": int(len(truth_xy[-1]) - last.missed), "false_tracks": labels.false_tracks,
            "track_swaps": labels.track_swaps, "step_ms_median": 1e3 * float(np.median(seconds)),
            "step_ms_p90": 1e3 * float(np.percentile(seconds, 90))}


def uavtrack_figures(scenario, run) -> dict:
    """The same figures of uavtrack's own run (confirmed tracks), its time being ``update_seconds``."""
    tracks = run.tracks
    out = figures(scenario, run, [t.ids[t.confirmed] for t in tracks], [t.states[t.confirmed, :2] for t in tracks],
                  run.update_seconds[1:])
    s = summary(run, scenario)
    assert math.isclose(out["gospa_mean"], s["gospa_mean"]), "GOSPA differs from simulation.summary's"
    assert out["targets_tracked_fraction"] == s["targets_tracked_fraction"], "tracked fraction differs"
    return {**out, "gospa_known_association_mean": s["gospa_known_association_mean"]}


def one_seed(base, association: str, transition: str, seed: int, steps: int) -> dict:
    scenario = base.with_parameters(**{"tracker.association": association})
    run = simulate_multi(scenario, "osa", seed, steps)
    echoes = replay_echoes(scenario, run)
    peer = run_stonesoup(scenario, run, echoes, association, transition)
    mine = uavtrack_figures(scenario, run)
    theirs = figures(scenario, run, peer["ids"], peer["xy"], peer["seconds"])
    bank = mine.pop("gospa_known_association_mean")
    return {"seed": seed, "echoes": int(sum(int(np.sum(c)) for c in run.echo_counts)),
            "gospa_known_association_mean": bank, "uavtrack": mine, "stonesoup": theirs,
            "stonesoup_over_uavtrack_gospa": theirs["gospa_mean"] / mine["gospa_mean"],
            "stonesoup_over_uavtrack_step_time": theirs["step_ms_median"] / mine["step_ms_median"]}


def medians(rows: list[dict]) -> dict:
    """Each figure's median over the seeds (per tracker, and of the ratios)."""
    out = {key: statistics.median(r[key] for r in rows)
           for key in ("gospa_known_association_mean", "stonesoup_over_uavtrack_gospa",
                       "stonesoup_over_uavtrack_step_time")}
    for tracker in ("uavtrack", "stonesoup"):
        out[tracker] = {key: statistics.median(r[tracker][key] for r in rows) for key in rows[0][tracker]}
    return out


def scenario_under_test():
    base = with_formation(with_targets(load_scenario(), TARGETS), UAVS).with_parameters(
        **SETTINGS, **{"tracker.initiation": "prior"})
    t = base.targets
    return base, {"targets": base.n_targets, "uavs": base.n_uavs, "detection_probability": t.detection_probability,
                  "clutter_rate": t.clutter_rate, "clutter_delay_window": t.clutter_delay_window.tolist(),
                  "clutter_doppler_window": t.clutter_doppler_window.tolist(), "initiation": t.initiation,
                  "controller": "osa", "gate_probability": t.gate_probability, "delete_misses": t.delete_misses,
                  "ospa_cutoff": t.ospa_cutoff, "ospa_order": t.ospa_order}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..S-1 (default 5)")
    parser.add_argument("--steps", type=int, default=300, help="steps per run (default 300)")
    parser.add_argument("--association", nargs="+", choices=("gnn", "jpda"), default=["gnn", "jpda"],
                        help="the associations compared, each with its own uavtrack runs (default both)")
    parser.add_argument("--transition", choices=("scenario", "cv"), default="scenario",
                        help="Stone Soup's motion model: the scenario's Q (default) or ConstantVelocity")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    args = parser.parse_args()
    if args.seeds < 1 or args.steps < 1:
        parser.error("--seeds and --steps must be at least 1")
    base, setup = scenario_under_test()
    check_models(base)
    results = {"scenario": setup, "seeds": args.seeds, "steps": args.steps, "transition": args.transition,
               "stonesoup_version": metadata.version("stonesoup"), "load_average_before": os.getloadavg()[0],
               "associations": {}}
    for association in args.association:
        rows = []
        for seed in range(args.seeds):
            print(f"{association}: seed {seed}", file=sys.stderr, flush=True)
            rows.append(one_seed(base, association, args.transition, seed, args.steps))
        results["associations"][association] = {"median": medians(rows), "per_seed": rows}
    results["load_average_after"] = os.getloadavg()[0]
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
