"""The scan step at a panel's approach (issue 17): find the panel, fit it, re-plan, or skip it.

A panel whose pose the mission knows only roughly (``pose_uncertainty``) is not brushed on
the mission's pose: before the first stroke the executor hands it to :class:`PanelAligner`
(``MissionExecutor(..., align=...)``), which

1. plans the scan (:func:`mission.alignment.scan_pattern`: ``lines`` sweeps up the slope and
   across it, past the prior's edges by the search window) and checks its budget: the window
   is the pose's uncertainty and the vehicle's reported accuracy in quadrature
   (:func:`mission.replan.prior_pose`); a window whose standoff the rangefinder cannot reach,
   or a scan longer than ``max_scan_s``, skips the panel with that reason;
2. flies it: the arm holds the first stroke's start pose (the rangefinder rides on the brush
   holder, looking along the approach direction), the vehicle flies each sweep's line at
   ``speed_m_s`` (a set-point ramp), and every rangefinder reading becomes a ray from the
   vehicle's estimated pose at that moment (:func:`mission.alignment.sensor_rays_ned`);
3. fits the panel (:func:`mission.alignment.estimate_panel`: plane, edges, pose) and refuses a
   poor fit (:func:`mission.alignment.refusal`: residual, points, an edge not found, a size or
   pose off the mission's): the panel is skipped with that reason;
4. re-plans it on the estimate (:func:`mission.replan.replan_panel`: eqs 15-19, W_c); the
   executor brushes the new plan. An infeasible re-plan skips the panel.

The refusal rule near the panel (issue 17: "refuse when the panel-relative estimate is not good
enough") replaces the absolute accuracy bound for a scanned panel: what counts is how far the
panel may be off *relative to the vehicle's estimate*: the fit's own position uncertainty and
the vehicle's drift from the scan to the panel's last stroke (the reported accuracy σ as a
first-order Gauss-Markov error of correlation time ``drift_tau_s``: the change over T has RMS
σ·√(2(1 − e^(−T/τ)))), which :meth:`PanelAligner.accuracy_refusal` holds to the executor's
``max_position_accuracy_m``. Panels without ``pose_uncertainty`` keep the absolute rule and are
flown exactly as before.

Frames: the scan and the fit run in the mission's NED (the rays are moved from the
autopilot's local frame by the offset of ``VehicleView.to_local``); m, rad, s.
"""

from __future__ import annotations

import asyncio
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from companion.accuracy import PositionAccuracy, accuracy_refusal
from companion.contracts import HoverSetpoint, Phase
from companion.naming import file_stem
from companion.supervisor import Severity
from hardware.interfaces import Rangefinder
from mission.airframe import Airframe
from mission.alignment import (
    Beam,
    FitLimits,
    PanelEstimate,
    PriorPose,
    estimate_panel,
    fine_samples,
    refusal,
    scan_duration_s,
    scan_pattern,
    sensor_rays_ned,
    sweep_extent,
    sweep_positions,
)
from mission.cog import hexacopter_centre
from mission.frames import body_to_ned
from mission.kinematics import forward_kinematics
from mission.loader import Mission
from mission.plan_io import PanelPlan
from mission.replan import prior_pose, replan_panel

if TYPE_CHECKING:
    from companion.executor import MissionExecutor

__all__ = ["VL53L1X_BEAM", "AlignConfig", "AlignRecord", "PanelAligner", "SensorMount",
           "plot_scan", "scan_geometry", "truth_report"]

VL53L1X_BEAM = Beam(math.radians(7.5), 0.2)
"""The arm's VL53L1X with its ROI narrowed to about a 15° cone (the simulator's model,
``sim_bridge.rangefinder.VL53L1X_SHORT``); the share of the footprint a target needs."""


@dataclass(frozen=True)
class SensorMount:
    """Where the rangefinder sits: ``offset_B`` (m, F_B axes) from the brush point, looking
    along ``axis_B`` (F_B, unit): 20° forward of straight down, along the brush's approach on a
    20° panel faced up-slope. The simulator mounts its rangefinder the same way
    (``sim_bridge.sim_hw.SimRangefinder``)."""

    axis_B: tuple[float, float, float] = (0.34202, 0.0, 0.93969)
    offset_B: tuple[float, float, float] = (0.0, 0.0, -0.03)


@dataclass
class AlignConfig:
    """Scan settings. ``spacing_m``: between samples on the plane (sets the line speed with
    the rangefinder's rate); ``lines``: sweeps up the slope (``cross_lines`` across it);
    ``speed_m_s``: the vehicle along a sweep (at most); ``max_scan_s``: the scan's time
    budget; ``drift_tau_s``: the correlation time of the vehicle's position error (s);
    ``fit``: the fit's limits; ``beam``: the rangefinder's; ``rate_hz``: its reading rate;
    ``range_margin``: the share of the rangefinder's maximum range the planned standoff may
    use."""

    spacing_m: float = 0.01
    lines: int = 2
    # the sweeps across the slope are what fixes the azimuth (the sweeps' offsets are free
    # up to the vehicle's wander). Three across and serpentine sweeps do better on the
    # examples' panels (bench/alignment.py: 0/30 refused against 1/30) but the tiny mission's
    # 0.30 x 0.25 m panel, flown so, was refused (its azimuth 11 deg off: outside the prior's
    # gate); two and one way are what the flights tested (tests/companion/test_align.py)
    cross_lines: int = 2
    serpentine: bool = False
    # coarse-then-fine (mission.alignment.sweep_extent / fine_samples / sweep_positions):
    # the first sweep up the slope and the first across fly the whole search window
    # coarse_speed x faster (speed_up), each placing the other direction's later sweeps onto
    # the panel it saw; the later sweeps fly only the extent their direction's coarse sweep
    # saw and fine_margin_m either side; not on a panel under four footprint radii either way
    # (coarse_for). bench/alignment.py --seeds 2 against --full-scan: time per panel with
    # exact poses 1.198 -> 1.130 (the budget of the flights' scans), rtk 0/30 refused either
    # way, max tilt error 0.92 -> 0.67 deg, min cleaned 0.984 either way. A margin of 0.12 m:
    # 1.125 but exact poses' min cleaned 0.977 (the edges less well seen, corner 12 mm off)
    coarse_fine: bool = True
    coarse_speed: float = 2.0
    fine_margin_m: float = 0.16
    speed_m_s: float = 0.15
    rate_hz: float = 20.0
    max_scan_s: float = 150.0
    # the scan's time (mission.alignment.scan_duration_s) as the simulated flights fly it:
    # between sweeps the vehicle moves at move_speed_m_s plus move_settle_s (accelerating,
    # braking, closing in to 2 x position_tolerance_m), and each sweep ends sweep_lag_s after
    # its ramp (the vehicle lags it). Fitted to the tiny panel's RTK flight (AlignRecord's
    # flown_s against budget_s; tests/companion/test_align.py holds them within 10 %): moves
    # of 0.78-0.99 m took 3.0-3.1 s, sweeps 0.6 s more than their ramps
    move_speed_m_s: float = 0.7
    move_settle_s: float = 2.0
    sweep_lag_s: float = 0.6
    # after the scan the executor climbs to transit altitude and comes down to the first
    # stroke's approach point: at the planner's 1 m/s climb (tiny flight: 2.0 m up, 1.6 m
    # down, 5.8 s with the approach's settle)
    transit_speed_m_s: float = 1.0
    drift_tau_s: float = 60.0
    range_margin: float = 0.85
    fit: FitLimits = field(default_factory=FitLimits)
    beam: Beam = VL53L1X_BEAM
    mount: SensorMount = field(default_factory=SensorMount)

    def budget_s(self, sweep: np.ndarray, origins: np.ndarray, end: np.ndarray | None = None,
                 spacing_m: float | None = None) -> float:
        """The scan's time (s) over the samples ``origins`` (N, 3) of ``sweep`` (N,) as flown,
        in that order (a coarse sweep: every ``speed_up``-th sample), ``spacing_m`` apart on
        the plane (default ``spacing_m``; a sweep flies at ``speed_m_s``, at most one
        ``spacing_m`` a reading), then the moves through ``end`` (the origins' frame), if
        given (:func:`mission.alignment.scan_duration_s`)."""
        spacing = self.spacing_m if spacing_m is None else float(spacing_m)
        speed = min(self.speed_m_s, self.spacing_m * self.rate_hz)
        return scan_duration_s(sweep, origins, rate_hz=speed / spacing,
                               move_speed_m_s=self.move_speed_m_s, settle_s=self.move_settle_s,
                               sweep_lag_s=self.sweep_lag_s, end=end,
                               end_speed_m_s=self.transit_speed_m_s)

    def coarse_for(self, width_m: float, length_m: float, standoff_m: float) -> bool:
        """Whether a panel ``width_m`` x ``length_m`` is scanned coarse-then-fine: with
        ``coarse_fine`` on and the panel at least four footprint radii at ``standoff_m`` both
        ways. A smaller one (the tiny mission's 0.30 x 0.25 m) flies the whole window on every
        sweep: trimmed, its short runs up the slope left the tilt to a few readings per sweep
        (the tiny RTK flight: 2.6 deg off, the holder out of its middle half on two strokes;
        0.04 deg scanned in full)."""
        return self.coarse_fine and min(width_m, length_m) >= \
            4.0 * float(self.beam.radius(standoff_m))

    def speed_up(self, size_m: float, standoff_m: float) -> float:
        """How much faster than ``speed_m_s`` a coarse sweep over a panel ``size_m`` long
        in its direction flies: ``coarse_speed``, or 1 when the panel is shorter than four
        footprint radii at ``standoff_m`` (the fit keeps only the readings a radius inside the
        ends: on the tiny 0.30 x 0.25 m panel, 4-7 a coarse sweep, and no plane was found)."""
        if not self.coarse_fine or size_m < 4.0 * float(self.beam.radius(standoff_m)):
            return 1.0
        return max(1.0, float(self.coarse_speed))


@dataclass
class AlignRecord:
    """What the scan found on one panel (the report's row): the mission's and the estimated
    pose (corner NED m, azimuth and tilt rad), the fit's residual and points, the refusal (or
    None), the scan's duration (simulated s: from the approach's start to the last reading),
    the budget of its sweeps and the moves between them (``budget_s``, ``AlignConfig.budget_s``)
    and that part as flown (``flown_s``: from the first sweep's start), and the samples (for
    the plots)."""

    panel: str
    mission_corner: np.ndarray
    mission_azimuth_rad: float
    mission_tilt_rad: float
    width_m: float = 0.0
    length_m: float = 0.0
    corner: np.ndarray | None = None
    azimuth_rad: float | None = None
    tilt_rad: float | None = None
    rms_m: float | None = None
    points: int = 0
    refused: str | None = None
    scan_s: float = 0.0
    budget_s: float | None = None
    flown_s: float | None = None
    relative_accuracy_m: float | None = None
    origins: np.ndarray | None = None
    dirs: np.ndarray | None = None
    ranges: np.ndarray | None = None
    sweep: np.ndarray | None = None
    estimate: PanelEstimate | None = None
    cpu_s: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready (degrees for angles, m for lengths)."""
        def deg(v: float | None) -> float | None:
            return None if v is None else round(math.degrees(v), 3)
        def r2(v: float | None) -> float | None:
            return None if v is None else round(v, 2)
        return {"panel": self.panel, "refused": self.refused, "scan_s": round(self.scan_s, 2),
                "budget_s": r2(self.budget_s), "flown_s": r2(self.flown_s),
                "points": self.points,
                "rms_mm": None if self.rms_m is None else round(self.rms_m * 1000, 2),
                "mission": {"corner_ned_m": [round(float(v), 4) for v in self.mission_corner],
                            "azimuth_deg": deg(self.mission_azimuth_rad),
                            "tilt_deg": deg(self.mission_tilt_rad)},
                "estimated": None if self.corner is None else {
                    "corner_ned_m": [round(float(v), 4) for v in self.corner],
                    "azimuth_deg": deg(self.azimuth_rad), "tilt_deg": deg(self.tilt_rad)},
                "relative_accuracy_m": self.relative_accuracy_m}


def scan_geometry(af: Airframe, q_scan: np.ndarray, yaw: float, prior: PriorPose,
                  standoff_m: float, mount: SensorMount) -> tuple[np.ndarray, ...]:
    """The rangefinder's mount on the arm held at ``q_scan`` (rad) with the vehicle at
    heading ``yaw`` (rad): (its offset from the vehicle's centre, F_B m; its axis, F_B unit;
    the vector (NED m) from a planned sample's origin (:func:`mission.alignment.scan_pattern`
    at ``standoff_m`` over ``prior``'s plane) to where the vehicle is when the sensor, looking
    along its axis, sees that sample's point on the plane)."""
    p_M = np.asarray(forward_kinematics(af, q_scan).brush, float)
    hc = hexacopter_centre(af)
    mount_B = np.array([p_M[0] - hc[0], 0.0, p_M[1] - hc[1]]) + \
        np.asarray(mount.offset_B, float)
    axis_B = np.asarray(mount.axis_B, float)
    axis_B = axis_B / np.linalg.norm(axis_B)
    R = body_to_ned(0.0, 0.0, yaw)
    d, m = R @ axis_B, R @ mount_B
    N = prior.axes()[2]
    t_along = standoff_m / max(float(d @ -N), 0.3)
    # the sample's point is standoff along -N from its origin; the sensor t_along before it
    return mount_B, axis_B, -standoff_m * N - t_along * d - m


class PanelAligner:
    """The scan step (module docstring) for the panels of ``mission`` with a
    ``pose_uncertainty``, read with ``rangefinder`` (None: every such panel is skipped: it
    cannot be found). ``records``: what each scan found, by panel id."""

    def __init__(self, mission: Mission, rangefinder: Rangefinder | None,
                 cfg: AlignConfig | None = None, out_dir: Path | None = None) -> None:
        self.mission = mission
        self.out_dir = out_dir   # scan-<id>.npz per scan (the report's plots), None: not kept
        self.rf = rangefinder
        self.cfg = cfg or AlignConfig()
        self._panels = {str(p.id): p for p in mission.panels}
        self.records: dict[str, AlignRecord] = {}
        self._relative: dict[str, tuple[float, float]] = {}   # id -> (fit σ m, panel time s)
        self.scanning: str | None = None

    def wants(self, panel_id: str) -> bool:
        """Whether the panel is scanned before it is brushed (its pose is only roughly known)."""
        p = self._panels.get(str(panel_id))
        return p is not None and p.pose_uncertainty is not None

    # ---- the refusal rule -------------------------------------------------------------------
    def relative_accuracy(self, panel_id: str, acc_m: float | None) -> float | None:
        """The panel-relative accuracy (m) of a scanned panel with the vehicle's reported
        accuracy ``acc_m`` (module docstring), None when unknown or not scanned."""
        got = self._relative.get(str(panel_id))
        if got is None or acc_m is None:
            return None
        sig, t = got
        drift = acc_m * math.sqrt(2.0 * (1.0 - math.exp(-t / self.cfg.drift_tau_s)))
        return float(math.hypot(sig, drift))

    def supervised(self, panel_id: str, acc_m: float | None) -> float | None:
        """The accuracy the supervisor's rule holds near ``panel_id`` (m): the reported one
        for a panel not scanned, the panel-relative one once scanned; None (not judged) while
        the scan runs: its window was checked against the reported accuracy before it began."""
        pid = str(panel_id)
        if not self.wants(pid):
            return acc_m
        if pid not in self._relative:
            return None if self.scanning == pid else acc_m
        return self.relative_accuracy(pid, acc_m)

    def accuracy_refusal(self, panel_id: str, acc: PositionAccuracy | float | None,
                         bound_m: float) -> tuple[str, str] | None:
        """The executor's pre-clean check: the absolute rule
        (:func:`companion.accuracy.accuracy_refusal`) for a panel not scanned, the
        panel-relative one for a scanned panel. (short line, full reason) or None."""
        if str(panel_id) not in self._relative:
            return accuracy_refusal(acc, bound_m)
        value = acc.value_m if isinstance(acc, PositionAccuracy) else acc
        rel = self.relative_accuracy(panel_id, value)
        if rel is None:
            return ("pos accuracy unknown", "position accuracy unknown: the panel-relative "
                    "estimate cannot be bounded: refused to clean")
        if rel > bound_m:
            return (f"panel-rel accuracy {rel:.2f}m > {bound_m:.2f}m",
                    f"panel-relative accuracy {rel:.3f} m (fit and the vehicle's drift over "
                    f"the panel at {value:.2f} m reported) > {bound_m:.2f} m: refused to clean")
        return None

    def forget(self, panel_id: str) -> None:
        """The panel is over (or its approach restarts): its relative estimate is stale."""
        self._relative.pop(str(panel_id), None)

    # ---- the step ---------------------------------------------------------------------------
    async def before_panel(self, ex: MissionExecutor, pp: PanelPlan) -> PanelPlan:
        """``pp`` itself for a panel not scanned; else scan, fit and re-plan (module
        docstring): the plan to brush, or :class:`companion.executor.PanelAborted` (skipped)
        with the reason."""
        from companion.executor import PanelAborted

        pid = str(pp.id)
        self.forget(pid)
        if not self.wants(pid) or not pp.segments:
            return pp
        panel = self._panels[pid]
        rec = AlignRecord(pid, np.asarray(panel.corner_ned_m, float).copy(),
                          float(panel.azimuth_rad), float(panel.tilt_rad),
                          float(panel.width_m), float(panel.length_m))
        self.records[pid] = rec

        def skip(why: str) -> PanelAborted:
            rec.refused = why
            ex._event(ex._now(), "alignment", **rec.to_dict())
            return PanelAborted(f"alignment: {why}", status="skipped", retry=False)

        if self.rf is None:
            raise skip("no rangefinder to find a panel whose pose is uncertain")
        acc = ex.v.position_accuracy()
        if acc is None:
            raise skip("position accuracy unknown: no search window for the scan")
        prior = prior_pose(panel, float(acc))
        standoff = 1.5 * prior.position_m + 0.15
        reach = self.cfg.range_margin * float(self.rf.max_range_m)
        if standoff > reach:
            raise skip(f"the search window ±{prior.position_m:.2f} m (pose ±"
                       f"{panel.pose_uncertainty.position_m:g} m, vehicle {acc:.2f} m) needs a "
                       f"{standoff:.2f} m standoff, beyond the rangefinder's {reach:.2f} m")
        O, D, sw = scan_pattern(prior, standoff_m=standoff, spacing_m=self.cfg.spacing_m,
                                lines=self.cfg.lines, cross_lines=self.cfg.cross_lines,
                                serpentine=self.cfg.serpentine)
        speed = min(self.cfg.speed_m_s, self.cfg.spacing_m * self.cfg.rate_hz)
        budget = self.cfg.budget_s(sw, O)
        if budget > self.cfg.max_scan_s:
            raise skip(f"the scan would take {budget:.0f} s (budget {self.cfg.max_scan_s:.0f} s)")
        seg = pp.segments[0]
        yaw = float(seg.yaw_rad)
        q_scan = np.asarray(seg.strokes[0].q_a[0], float)
        mount_B, axis_B, origin_to_vehicle = scan_geometry(ex.arm.af, q_scan, yaw, prior,
                                                           standoff, self.cfg.mount)
        shift = ex.v.to_local(np.zeros(3)) - np.zeros(3)   # mission NED -> local: a translation
        def rays(got: list) -> tuple[np.ndarray, ...]:
            P = np.array([s[0] for s in got]) - shift
            rpy = np.array([s[1:4] for s in got])
            Os, Ds = sensor_rays_ned(P, rpy[:, 0], rpy[:, 1], rpy[:, 2], mount_B, axis_B)
            return P, rpy, Os, Ds, np.array([s[4] for s in got]), np.array([s[5] for s in got])

        # every sweep as its planned samples (kept: a fine sweep flies only part of them) and a
        # move (the sweeps across go where the coarse sweep up the slope found the panel)
        keep = np.ones(len(O), bool)
        moved = {k: np.zeros(3) for k in dict.fromkeys(sw.tolist())}
        order = list(moved)
        ups, crosses = order[:self.cfg.lines], order[self.cfg.lines:]
        coarse = ({ups[0], crosses[0]} if crosses and self.cfg.coarse_for(
            panel.width_m, panel.length_m, standoff) else set())
        if coarse:   # the two coarse sweeps first: each places the other direction's sweeps
            order = [ups[0], crosses[0], *ups[1:], *crosses[1:]]

        to_vehicle = origin_to_vehicle + shift      # a sample's origin -> the vehicle (local)

        def ends(k: int) -> tuple[np.ndarray, np.ndarray]:
            ii = np.flatnonzero((sw == k) & keep)
            if ii.size == 0:
                ii = np.flatnonzero(sw == k)
            return tuple(O[i] + to_vehicle + moved[k] for i in (ii[0], ii[-1]))

        t0, c0 = ex._now(), _time.process_time()
        ex._phase(Phase.APPROACH, f"PS scan {pid}")
        samples: list[tuple[np.ndarray, float, float, float, float, int]] = []
        first = ends(order[0])[0].copy()
        first[2] = min(first[2], ex.v.to_local(
            np.array([0.0, 0.0, -float(ex.plan.transit_alt_m)]))[2])
        self.scanning = pid
        height = None
        t_first: float | None = None
        try:
            await ex._reach(first, yaw, ex.cfg.transit_tolerance_m, ex.cfg.goto_timeout_s)
            await ex.arm.move_to(q_scan, ex.cfg.arm_timeout_s)
            for k in order:
                a, b = ends(k)
                # from a standstill: started on the move (no settle), the tiny panel's sweeps
                # wandered 3 cm in height and its fit 1.8 deg in tilt (0.04 settled)
                await ex._reach(a, yaw, 2 * ex.cfg.position_tolerance_m,
                                ex.cfg.goto_timeout_s, settle_s=ex.cfg.settle_s)
                t_first = ex._now() if t_first is None else t_first
                n0 = len(samples)
                fast = (self.cfg.speed_up(panel.width_m if k in crosses else panel.length_m,
                                          standoff) if k in coarse else 1.0)
                await self._sweep(ex, k, a, b, yaw, speed * fast, samples)
                if k in coarse and len(samples) - n0 >= 4:
                    height = self._refine(prior, O, D, sw, keep, moved, k in crosses,
                                          rays(samples[n0:]), ups, crosses, height)
        finally:
            self.scanning = None
        rec.scan_s = ex._now() - t0
        rec.flown_s = None if t_first is None else ex._now() - t_first
        rec.budget_s = self.cfg.budget_s(
            np.concatenate([sw[(sw == k) & keep] for k in order]),
            np.concatenate([O[(sw == k) & keep] + moved[k] for k in order]))
        if len(samples) < 3:
            raise skip(f"only {len(samples)} rangefinder readings over the scan")
        P, rpy, Os, Ds, r, swk = rays(samples)
        rec.origins, rec.dirs, rec.ranges, rec.sweep = Os, Ds, r, swk
        if self.out_dir is not None:
            np.savez_compressed(self.out_dir / f"scan-{file_stem(pid)}.npz", origins=Os,
                                dirs=Ds, ranges=r, sweep=swk, vehicle=P, rpy=rpy)
        # the sweeps' offsets may wander by the vehicle's vertical error over the scan
        # (1.5 x the horizontal accuracy reported, decorrelating over drift_tau_s)
        wander = 1.5 * float(acc) * math.sqrt(
            2.0 * (1.0 - math.exp(-rec.scan_s / self.cfg.drift_tau_s)))
        est = estimate_panel(prior, Os, Ds, r, swk, limits=self.cfg.fit, beam=self.cfg.beam,
                             sweep_offset_sigma_m=max(wander, 1e-3))
        rec.cpu_s = _time.process_time() - c0
        rec.estimate = est
        if est is not None:
            rec.corner, rec.azimuth_rad, rec.tilt_rad = est.corner_ned, est.azimuth_rad, \
                est.tilt_rad
            rec.rms_m, rec.points = est.rms_m, est.points
        why = refusal(est, prior, self.cfg.fit)
        rec.refused = why
        if self.out_dir is not None:
            plot_scan(rec, self.out_dir / f"scan-{file_stem(pid)}.png")
        if why is not None:
            raise skip(why)
        new = replan_panel(self.mission, panel, est)
        if not new.feasible:
            raise skip(new.reason)
        # the fit's own position uncertainty: the edges' scatter, at least the residual
        scatter = [float(np.std(v)) for v in est.edges.values() if len(v) > 1]
        sig = max([est.rms_m, *scatter])
        self._relative[pid] = (sig, rec.scan_s + float(new.duration_s))
        rec.relative_accuracy_m = self.relative_accuracy(pid, float(acc))
        ex._event(ex._now(), "alignment", **rec.to_dict())
        ex._notify(f"PS {pid} found: tilt {math.degrees(est.tilt_rad):.1f}deg "
                   f"rms {est.rms_m * 1000:.1f}mm"[:50], Severity.INFO)
        return new

    def _refine(self, prior: PriorPose, O: np.ndarray, D: np.ndarray, sw: np.ndarray,
                keep: np.ndarray, moved: dict[int, np.ndarray], across: bool,
                got: tuple[np.ndarray, ...], ups: list[int], crosses: list[int],
                height: float | None) -> float | None:
        """After a coarse sweep (its samples' rays ``got``; ``across`` the slope or up it):
        where it saw the panel (:func:`mission.alignment.sweep_extent`) trims the other sweeps
        of its direction (``keep``, :func:`fine_samples`) and moves the other direction's
        sweeps still to fly onto it (``moved``, :func:`sweep_positions`: the first sweep up
        the slope places those across at u, the first across those up at x). Returns the
        surface's height it saw (m above the prior's plane: the next coarse sweep's check),
        or ``height`` when it saw no panel."""
        _P, _rpy, Os, Ds, r, _sw = got
        ext = sweep_extent(prior, Os + r[:, None] * Ds, across, height_m=height)
        if ext is None:
            return height
        mine, other = (crosses, ups) if across else (ups, crosses)
        if mine[1:]:
            keep &= fine_samples(prior, O, D, sw, mine[1:], ext, across,
                                 margin_m=self.cfg.fine_margin_m)
        X, U, _ = prior.axes()
        axis, size = (X, prior.width_m) if across else (U, prior.length_m)
        planned = size * (np.arange(len(other)) + 0.5) / len(other)
        # the coarse sweep of the other direction, flown already, stays where it was
        for i, (j, v) in enumerate(zip(other, sweep_positions(ext, len(other)), strict=True)):
            if not (across and i == 0):
                moved[j] = moved[j] + (v - planned[i]) * axis
        return ext[2]

    async def _sweep(self, ex: MissionExecutor, k: int, a: np.ndarray, b: np.ndarray,
                     yaw: float, speed: float, out: list) -> None:
        """Fly from ``a`` to ``b`` (local NED) at ``speed`` on a set-point ramp, one ray per
        rangefinder reading; sweep id ``k``."""
        rf = self.rf
        assert rf is not None
        length = float(np.linalg.norm(b - a))
        dur = length / speed
        period = 1.0 / self.cfg.rate_hz
        t0 = ex._now()
        sent = -math.inf
        rf.read()     # drop a reading taken before the sweep
        axis = (b - a) / length if length > 0 else np.zeros(3)
        # the vehicle lags its set-point ramp (at 0.3 m/s by ~0.3 m): the sweep ends when the
        # vehicle, not the ramp, is at its end (or the ramp's time again has passed)
        tol = 2 * ex.cfg.position_tolerance_m
        while True:
            now = ex._now()
            s = min(1.0, (now - t0) / dur) if dur > 0 else 1.0
            if now - sent >= 0.1:
                await ex.v.goto(HoverSetpoint(a + s * (b - a), yaw))
                sent = now
            got = rf.read()
            pos, att = ex.v.position(), ex.v.attitude()
            if got is not None and pos is not None and att is not None:
                rng = math.nan if got.range_m is None else float(got.range_m)
                out.append((np.asarray(pos, float).copy(), float(att.roll), float(att.pitch),
                            float(att.yaw), rng, int(k)))
            if s >= 1.0 and (pos is None or float((np.asarray(pos, float) - a) @ axis)
                             >= length - tol or now - t0 >= 2 * dur + 3.0):
                return
            await asyncio.sleep(period)





def plot_scan(rec: AlignRecord, path: Path) -> Path | None:
    """The scan and its fit as a PNG at ``path``: left, every reading's point in the estimated
    panel frame (x_S across, u up the slope; colour: height above the fitted plane, mm) with the
    estimated rectangle and the mission's (dashed); right, the heights along each sweep. None
    when the scan kept no samples."""
    if rec.origins is None or rec.ranges is None or rec.sweep is None or rec.dirs is None:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mission.frames import panel_surface_axes_ned

    est = rec.estimate
    P = rec.origins + rec.ranges[:, None] * rec.dirs
    ok = np.isfinite(P).all(axis=1)
    Xm, Um, _ = panel_surface_axes_ned(rec.mission_azimuth_rad, rec.mission_tilt_rad)
    if est is not None:
        X, U, _ = est.axes()
        c = est.corner_ned
        h = est.plane.height(P)
    else:
        X, U, c = Xm, Um, rec.mission_corner
        h = np.full(P.shape[0], np.nan)
    x, u = (P - c) @ X, (P - c) @ U
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    sc = a1.scatter(x[ok], u[ok], c=np.clip(h[ok] * 1000, -30, 30), s=6, cmap="coolwarm")
    fig.colorbar(sc, ax=a1, label="height above the fitted plane (mm, clipped at ±30)")
    for corner, ax_x, ax_u, style, label in ((rec.corner, X, U, "-", "estimated"),
                                             (rec.mission_corner, Xm, Um, "--", "mission")):
        if corner is None:
            continue
        pts = np.array([corner, corner + rec.width_m * ax_x,
                        corner + rec.width_m * ax_x + rec.length_m * ax_u,
                        corner + rec.length_m * ax_u, corner])
        a1.plot((pts - c) @ X, (pts - c) @ U, style, color="k", label=label)
    a1.set_xlabel("x_S across the slope (m)")
    a1.set_ylabel("u up the slope (m)")
    a1.set_aspect("equal")
    a1.legend(loc="upper right", fontsize=8)
    fit = "no plane" if rec.rms_m is None else f"rms {rec.rms_m * 1000:.1f} mm"
    title = f"panel {rec.panel}: scan {rec.scan_s:.0f} s, {rec.points} points, {fit}"
    a1.set_title(title + ("" if rec.refused is None else f"\nrefused: {rec.refused}"[:90]),
                 fontsize=9)
    for k in np.unique(rec.sweep):
        ii = (rec.sweep == k) & ok
        a2.plot(np.flatnonzero(ii), h[ii] * 1000, ".", ms=3, label=f"sweep {k}")
    a2.set_xlabel("sample")
    a2.set_ylabel("height above the fitted plane (mm)")
    a2.set_ylim(-60, 60)
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def truth_report(events: list[dict[str, object]], truth: dict[str, tuple[np.ndarray, float,
                 float, float, float]]) -> list[dict[str, object]]:
    """The per-panel alignment report of a simulated flight: every ``alignment`` event
    (the estimated pose vs the mission's, the residual, the refusal) with, where the estimate
    exists, its error against the truth (``truth``: panel id -> (corner NED m in the
    mission's frame, azimuth rad, tilt rad, width m, length m)):
    ``mission.alignment.pose_errors`` (offset m, tilt deg, azimuth deg, corner m, ...)."""
    from mission.alignment import pose_errors

    out = []
    for e in events:
        if e.get("kind") != "alignment":
            continue
        row = {k: v for k, v in e.items() if k not in ("kind",)}
        est = e.get("estimated")
        t = truth.get(str(e.get("panel")))
        if isinstance(est, dict) and t is not None:
            err = pose_errors(np.asarray(est["corner_ned_m"], float),
                              math.radians(float(est["azimuth_deg"])),
                              math.radians(float(est["tilt_deg"])), *t)
            row["error_vs_truth"] = {k: round(float(v), 5) for k, v in err.items()}
        out.append(row)
    return out
