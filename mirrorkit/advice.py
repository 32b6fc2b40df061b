"""What would make a failing log pass: the nearest settings that pass, each as a command line.

When ``verify-limits`` fails, four settings are searched, one at a time, the others as given:

========================  =====================================================  ================
setting                   searched for                                           range
========================  =====================================================  ================
``--up y`` (or ``z``)     the other vertical axis, when a ``vertical_axis``      —
                          finding suggests it or the reader says Y-up
``--scale S``             the largest displacement scale that passes             [0.01, S_given)
``--rotation-scale R``    the largest rotation scale (``--orientation scaled``)  [0, R_given)
``--time-scale F``        the smallest slow-down that passes                     (F_given, 10]
``--place auto``          the placement search of :mod:`mirrorkit.motion.placement`     —
``--home Q``              the best conditioned home within the limits, when the  —
                          home in force is near a singularity
                          (:func:`mirrorkit.robot.model.conditioned_home`)
combined                  only when none passes alone: scale, rotation scale     λ ∈ [0, 1]
                          and slow-down moved together (:meth:`_Search.combined`)
========================  =====================================================  ================

**Bounded search.** Each range is first tried at its safe end, then bisected — geometrically for
the scale and the slow-down (to a ratio of 1.15 between the bounds), linearly for the rotation
scale (to 0.05) — on a *preview*: the log already read, with the command at
:data:`PREVIEW_RATE_HZ` instead of 1 kHz, judged on every check but :data:`RATE_BOUND_CHECKS`. On a
long log a preview runs only the *stretches where runs failed*
(:func:`mirrorkit.pipeline.verify_stretches`): around the first and the worst failing sample of
each failing check of the run advised (and of every check of a value that failed), each
after a run-up of :data:`RUN_UP_S` in which the arm, started at rest on the stretch's first
target, comes to follow the command as the whole run does; where these would cover more than
:data:`STRETCHES_MAX_SHARE` of the log, the preview runs it whole
(:func:`mirrorkit.pipeline.verify_inspection_streamed`). A preview simulates no arm (it does not
judge the tracking). So a preview costs a few seconds of the log whatever its length.

**Checked.** The best candidate is then checked (:meth:`_Search.check`) before it is suggested:

- when its command holds at most :data:`FULL_CHECK_MAX_SAMPLES` samples (30 s at 1 kHz), on the
  whole log at the run's own rate, every check, as ``verify-limits`` runs it;
- when longer, first on the whole log at the preview rate (every check but the tracking), then at
  the run's own rate, every check, on the stretches where runs failed and, :data:`NEAR_HALF_S`
  either side, where that preview came within :data:`NEAR_MARGIN` of a limit it does not hold
  by construction (the worst sample of each such check) or went beyond one it does not judge;
  where these would cover more than :data:`STRETCHES_MAX_SHARE` of the log, where the runs
  failed all over, or where the run's own rate is the preview's, on the whole log at its own rate.

The suggestion says which (``checked``). If the check fails, where it failed joins the stretches,
and at most :data:`FULL_RATE_RETRIES` safer values (each first previewed there) are checked. A
run that is only judged pass or fail — every one of the search — stops at its first failing
sample. The search costs about half a plain run on a long log, and a full one per passing setting
on a short one, where the start-up dominates (docs/performance.md); the report is deterministic.
Values are rounded to two significant digits (the rotation scale to 0.05) before they are tried,
so the printed value is the tested one.

The check of a long log is not the whole run at 1 kHz: a value could pass it and fail elsewhere
at 1 kHz where the preview was comfortably within the limits. Of 110 such suggestions on 70
random failing logs, none did (``tests/bench/test_soak_advice.py``, docs/performance.md;
``tests/test_advice.py`` re-runs every printed command in full); run the printed command to have
the whole log checked at 1 kHz.

The search assumes that a smaller scale, a smaller rotation scale and a slower replay are no harder
for the arm; a suggestion is only made once its value has passed its check, so a wrong assumption
costs a suggestion. Where nothing in a range passes, the advice says so, with the failing checks at
the range's safe end and the size of the motion there.

Pure library code: it calls the pipeline and returns data; the CLI prints it.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mirrorkit.config import VerifyConfig
from mirrorkit.core import quat
from mirrorkit.core.errors import ConfigError
from mirrorkit.motion.placement import place
from mirrorkit.motion.retarget import vertical_axis_finding
from mirrorkit.pipeline import (
    UPSAMPLED_FORMATS,
    Progress,
    Stretch,
    verify_inspection_streamed,
    verify_stretches,
)
from mirrorkit.results import Advice, Inspection, Suggestion, VerifyRun, VerifySummary
from mirrorkit.robot.model import Robot, condition_number, with_conditioned_home
from mirrorkit.verification.attribution import describe

if TYPE_CHECKING:
    from mirrorkit.verification.checks import Check

#: Output rate of the preview runs [Hz].
PREVIEW_RATE_HZ = 100
#: Checks a preview does not judge: the simulated arm's controller runs at the command's rate
#: (at 100 Hz its tracking is not the 1 kHz arm's), and the torque rate is a difference at that
#: rate. The full-rate run judges them.
RATE_BOUND_CHECKS = ("tracking_error", "torque_rate")
#: Safer values tried at full rate when the preview's best fails there.
FULL_RATE_RETRIES = 2
#: The smallest displacement scale searched: a turtlebot's or a room-sized capture may need 0.02.
SCALE_MIN = 0.01
TIME_SCALE_MAX = 10.0
#: Bisection stops when hi/lo (scale, slow-down) or hi − lo (rotation scale) is at most this.
RATIO_TOLERANCE = 1.15
ROTATION_TOLERANCE = 0.05
#: A preview of a long log runs the stretches where it fails only: each judged from
#: STRETCH_BEFORE_S before a failing check's first and worst samples to STRETCH_AFTER_S after
#: them, after a run-up of RUN_UP_S (the log's own seconds); where these cover more than
#: STRETCHES_MAX_SHARE of the log, the preview runs it whole.
STRETCH_BEFORE_S = 1.0
STRETCH_AFTER_S = 3.0
RUN_UP_S = 3.0
STRETCHES_MAX_SHARE = 0.5
#: Safer values previewed, after a full-rate run failed, before the next full-rate run.
PREVIEW_RETRIES = 3
#: A value is checked over the whole log at the full rate when its command holds at most this
#: many samples (30 s at 1 kHz: about a third of the plain run, start-up included); a longer one
#: on the whole log at the preview rate and at the full rate on the stretches nearest a limit
#: (:meth:`_Search.check`).
FULL_CHECK_MAX_SAMPLES = 30_000
#: The check at the full rate runs, besides the stretches where runs failed, NEAR_HALF_S either
#: side of the worst sample of each check that came within NEAR_MARGIN of its limit (a margin of
#: 0.5: half the limit left) on the preview of the whole log.
NEAR_HALF_S = 1.0
NEAR_MARGIN = 0.5


def with_options(argv: Sequence[str], options: Sequence[str]) -> list[str]:
    """``argv`` with ``options`` (``["--scale", "0.3", ...]``) replacing the same options' values.

    ``argv`` holds every option that takes a value as two tokens (``--scale 0.3``), as the CLI
    writes it; an option in ``options`` that ``argv`` has is removed with its value, then all of
    ``options`` are appended.
    """
    names = {tok for tok in options if tok.startswith("--")}
    out: list[str] = []
    skip = False
    for tok in argv:
        if skip:
            skip = False
            continue
        if tok in names:
            skip = True
            continue
        out.append(tok)
    return out + list(options)


def _sig2(x: float, direction: str) -> float:
    """x rounded to two significant digits, ``"down"`` or ``"up"``."""
    if x <= 0:
        return 0.0
    exp = math.floor(math.log10(x)) - 1
    step = 10.0**exp
    k = math.floor(x / step + 1e-9) if direction == "down" else math.ceil(x / step - 1e-9)
    return float(f"{k * step:.2g}")


#: Failing checks named in a message, the worst first.
_NAMED_CHECKS = 3


def _failing(trial: _Trial) -> str:
    """The worst failing checks of a trial (by margin), with the main cause of a pose check's worst
    interval, e.g. ``ik_residual 42 mm (limit 1 mm; reach: target beyond the arm's reach (80 %))``."""
    failing = sorted(
        (c for c in trial.checks if not c.passed), key=lambda c: (c.margin is None, c.margin or 0.0)
    )
    parts = []
    for c in failing[:_NAMED_CHECKS]:
        if c.value is None or c.limit is None:
            parts.append(c.id)
        else:
            unit = c.unit.replace("*", "·")
            joint = f", {c.joint}" if c.joint else ""
            intervals = (c.details or {}).get("intervals") or []
            worst = max(intervals, key=lambda i: i["worst"], default=None)
            cause = f"; {describe(worst['causes'][0])}" if worst and worst["causes"] else ""
            parts.append(
                f"{c.id} {c.value:.4g} {unit}".rstrip()
                + f" (limit {c.limit:.4g} {unit}".rstrip()
                + f"{joint}{cause})"
            )
    more = len(failing) - _NAMED_CHECKS
    text = ", ".join(parts) + (f" and {more} more" if more > 0 else "")
    # A preview's numbers are those of the coarser grid (accelerations, residuals and condition
    # numbers differ from a full-rate run's), maybe of some stretches of the log only; a run that
    # stopped at its first failure has the numbers of the command up to there: say so.
    where = ""
    if trial.stretches:
        where = f"{trial.stretches} stretch{'es' if trial.stretches > 1 else ''} of the log"
    if trial.preview:
        return f"{text} (on the {PREVIEW_RATE_HZ} Hz preview{' of ' + where if where else ''})"
    if where:
        return f"{text} (on {where})"
    if trial.run.stopped_ns is not None and trial.run.command.t0_ns is not None:
        at = (trial.run.stopped_ns - trial.run.command.t0_ns) * 1e-9
        return f"{text} (in the command's first {at:.3g} s: the run stops at its first failure)"
    return text


def advise(
    run: VerifyRun | VerifySummary,
    config: VerifyConfig,
    argv: Sequence[str],
    *,
    progress: Progress | None = None,
) -> Advice:
    """Search the nearest passing settings of a failing run (module docstring).

    Args:
        run: The failing run (its log as read and cleaned, its arm).
        config: Its parameters as given (before ``--place auto`` resolved its placement).
        argv: Its command line as tokens (``mirrorkit verify-limits LOG ...``), without outputs.
        progress: Told ``("advice", fraction)`` after each run.

    Returns:
        One suggestion per setting, and one for the settings together when none passes alone;
        none searched when ``input_coverage`` fails (no setting of the fit changes the log's
        coverage).
    """
    if not run.inspection.poses:
        raise ValueError("the advice runs the log again: give it the run with its poses (with_poses)")
    search = _Search(run.inspection, run.robot, config, progress)
    if run.upsampled is not None:
        search.speed_m_s = float(run.upsampled.stats.input_max_v_m_s)
    search.learn(run.checks, config.calibration.time_scale)
    coverage = next((c for c in run.checks if c.id == "input_coverage" and not c.passed), None)
    if coverage is not None:
        problem = (coverage.details or {}).get("problem") or "the accepted samples do not cover the log"
        why = f"nothing searched: input_coverage fails ({problem}); no fitting option changes the log"
        return Advice((_skipped("input_coverage", why),), 0, 0, PREVIEW_RATE_HZ)
    first: list[Suggestion] = []
    axis = _suggested_up(run.inspection, config)
    if axis is not None:
        first.append(search.up(argv, axis))
        if not first[0].passed:
            # The log says which axis is up: the other settings are searched read that way, so
            # that what they advise fits the recording as it was made, not a tilted reading of it.
            search.reread(up=axis)
            argv = with_options(argv, ("--up", axis))
    suggestions = [
        *first,
        search.scale(argv),
        search.rotation(argv),
        search.time(argv),
        search.placement(argv),
        *search.home(argv),
    ]
    if not any(s.passed for s in suggestions):
        suggestions.append(search.combined(argv))
    t0 = int(run.inspection.stream.t_ns[0])
    stretches = tuple(
        (
            round((x.start_ns - t0) * 1e-9, 3),
            round((x.judged_ns - t0) * 1e-9, 3),
            round((x.end_ns - t0) * 1e-9, 3),
        )
        for x in search.stretches() or ()
    )
    return Advice(tuple(suggestions), search.previews, search.full_runs, PREVIEW_RATE_HZ, stretches)


#: Runs expected per search, for the progress fraction.
_EXPECTED_RUNS = 24


class _Search:
    """The runs of one advice search, counted."""

    def __init__(
        self, inspection: Inspection, robot: Robot, config: VerifyConfig, progress: Progress | None
    ) -> None:
        self.inspection = inspection
        self.robot = robot
        self.config = config
        self.progress = progress
        self.previews = 0
        self.full_runs = 0
        up = config.upsample
        try:
            #: The up-sampler of the previews: at PREVIEW_RATE_HZ, unless the limits forbid it.
            self.preview_upsample = (
                dataclasses.replace(up, rate_hz=PREVIEW_RATE_HZ) if up.rate_hz > PREVIEW_RATE_HZ else up
            )
        except ConfigError:
            self.preview_upsample = up
        s = inspection.stream
        p, q = s.p[s.valid], s.q[s.valid]
        #: The diagonal of the hand's bounding box [m].
        self.extent_m = float(np.linalg.norm(np.ptp(p, axis=0)))
        #: The hand's largest rotation from its first orientation [deg].
        self.turn_deg = float(np.degrees(np.max(quat.rotation_angle(q[:1], q))))
        #: The input's peak speed as the report gives it (``input_max_v_m_s``, the up-sampler's
        #: accepted targets; :func:`advise` sets it from the run) [m/s].
        self.speed_m_s = 0.0
        #: Where the runs failed (the log's own times [ns]): the stretches a preview runs.
        self.failures: set[int] = set()

    def learn(self, failed: Sequence[Check], time_scale: float) -> None:
        """Note where the failing checks of a run (with this ``time_scale``) failed, first and
        worst, for the previews to run there."""
        self.failures |= self._log_times(failed, time_scale, nearest=False)

    def stretches(self) -> tuple[Stretch, ...] | None:
        """The stretches a preview runs (around :attr:`failures`, merged), or None for the whole
        log (no failure noted, or the stretches would cover more than STRETCHES_MAX_SHARE of it)."""
        return self._around(self.failures) if self.failures else None

    def _around(self, points: set[int], near: set[int] | None = None) -> tuple[Stretch, ...] | None:
        """The stretches around ``points`` (from STRETCH_BEFORE_S before to STRETCH_AFTER_S after)
        and ``near`` (NEAR_HALF_S each side), the log's own times [ns], merged, each after its
        run-up; None where they would cover more than STRETCHES_MAX_SHARE of the log, or for a
        command already up-sampled (:func:`verify_stretches` up-samples)."""
        t = self.inspection.stream.t_ns
        if not (points or near) or t.size < 2 or self.inspection.contents.format in UPSAMPLED_FORMATS:
            return None
        ns = 1_000_000_000
        wide = [(when - round(STRETCH_BEFORE_S * ns), when + round(STRETCH_AFTER_S * ns)) for when in points]
        half = round(NEAR_HALF_S * ns)
        spans: list[list[int]] = []
        for a, b in sorted(wide + [(when - half, when + half) for when in near or ()]):
            a, b = max(int(t[0]), a), min(int(t[-1]), b)
            if spans and a <= spans[-1][1]:
                spans[-1][1] = max(spans[-1][1], b)
            else:
                spans.append([a, b])
        run_up = round(RUN_UP_S * ns)
        out = tuple(Stretch(max(int(t[0]), a - run_up), a, b) for a, b in spans)
        covered = sum(s.end_ns - s.start_ns for s in out)
        return None if covered > STRETCHES_MAX_SHARE * (int(t[-1]) - int(t[0])) else out

    def _log_times(self, found: Sequence[Check], time_scale: float, *, nearest: bool) -> set[int]:
        """The log's own times [ns] of the first and worst failing samples of ``found`` (a run's
        checks at ``time_scale``); with ``nearest``, also the worst sample of every check that
        can fail (not held by the motion) and passed within NEAR_MARGIN of its limit."""
        t = self.inspection.stream.t_ns
        if t.size == 0:
            return set()
        t0 = int(t[0])  # retarget.stretch_time stretches about the log's first stamp
        out: set[int] = set()
        for c in found:
            if c.id == "input_coverage":
                continue
            whens: tuple[int | None, ...]
            if nearest and not c.passed:  # beyond on a check the preview does not judge
                whens = (c.first_violation_t_ns, c.t_ns)
            elif nearest:
                close = c.margin is not None and c.margin < NEAR_MARGIN
                whens = (c.t_ns,) if close and not c.held_by_motion else ()
            else:
                whens = () if c.passed else (c.first_violation_t_ns, c.t_ns)
            out |= {t0 + round((when - t0) / time_scale) for when in whens if when is not None}
        return out

    def reread(self, **calibration: Any) -> None:
        """Search from now on with these calibration settings in force (``up="y"``)."""
        self.config = dataclasses.replace(
            self.config, calibration=dataclasses.replace(self.config.calibration, **calibration)
        )

    def run(
        self,
        preview: bool,
        arm: Robot | None = None,
        *,
        stretches: tuple[Stretch, ...] | None = None,
        whole: bool = False,
        **changes: Any,
    ) -> _Trial:
        """The pipeline with ``changes`` to the calibration (and another ``arm``), at the preview
        or the full rate: on ``stretches``, or on the whole log (a preview runs the stretches
        where runs failed, unless ``whole``)."""
        cal = dataclasses.replace(self.config.calibration, **changes)
        up = self.preview_upsample if preview else self.config.upsample
        config = dataclasses.replace(self.config, calibration=cal, upsample=up)
        if preview:
            self.previews += 1
        else:
            self.full_runs += 1
        ignored = RATE_BOUND_CHECKS if preview else ()
        if preview and not whole and stretches is None:
            stretches = self.stretches()
        # A preview does not judge the tracking: it simulates no arm (a fifth of its time).
        if stretches is not None:
            run = verify_stretches(
                self.inspection,
                arm or self.robot,
                config,
                stretches,
                not_judged=ignored,
                simulated=not preview,
            )
        else:
            # Streamed, as verify-limits runs a log: memory bounded whatever the log's length (the
            # checks are the same bits as the whole run's); judged pass or fail, it stops at the
            # first failure.
            run = verify_inspection_streamed(
                self.inspection,
                arm or self.robot,
                config,
                stop_at_failure=True,
                not_judged=ignored,
                simulated=not preview,
            )
        if self.progress is not None:
            done = self.previews + self.full_runs
            self.progress("advice", min(done / _EXPECTED_RUNS, 0.99))
        judged = tuple(c for c in run.checks if c.id not in ignored)
        return _Trial(
            run, judged, preview and up.rate_hz != self.config.upsample.rate_hz, len(stretches or ())
        )

    def check(self, arm: Robot | None = None, **changes: Any) -> _Trial:
        """The check of a value before it is suggested (module docstring, "Checked"): the whole
        log at the full rate, when its command holds at most FULL_CHECK_MAX_SAMPLES samples;
        else the whole log on the preview, then, at the full rate, the stretches around where
        runs failed and where that preview came nearest each limit. The trial that decides is
        returned (:attr:`_Trial.checked` says what passed)."""
        time_scale = dataclasses.replace(self.config.calibration, **changes).time_scale
        t = self.inspection.stream.t_ns
        span_s = float(t[-1] - t[0]) * 1e-9 * time_scale if t.size > 1 else 0.0
        full = self.config.upsample.rate_hz
        if (
            span_s * full <= FULL_CHECK_MAX_SAMPLES
            or self.inspection.contents.format in UPSAMPLED_FORMATS
            or self.preview_upsample.rate_hz == full  # the run is at the preview's rate already
            or (self.failures and self._around(self.failures) is None)  # failing all over
        ):
            return dataclasses.replace(self.run(False, arm, **changes), checked=_whole_log(full))
        whole = self.run(True, arm, whole=True, **changes)
        if not whole.passed:
            return whole
        stretches = self._around(self.failures, self._log_times(whole.run.checks, time_scale, nearest=True))
        if stretches is None:  # near a limit all over: the whole log at the full rate
            return dataclasses.replace(self.run(False, arm, **changes), checked=_whole_log(full))
        run = self.run(False, arm, stretches=stretches, **changes)
        n = len(stretches)
        where = (
            f"checked on the whole log at {whole.run.config.upsample.rate_hz:g} Hz and at {full:g} Hz "
            f"on the {n} stretch{'es' if n > 1 else ''} where runs failed or came nearest a limit"
        )
        return dataclasses.replace(run, checked=where)

    def nearest(
        self,
        changes: Callable[[float], dict[str, Any]],
        safe: float,
        given: float,
        midpoint: Callable[[float, float], float],
        close: Callable[[float, float], bool],
        safer: Callable[[float], float | None],
    ) -> _Outcome:
        """The value nearest ``given`` that passes, searched between the ``safe`` end and it.

        The safe end is previewed first; then the interval between the last value that passed
        (``good``) and the last that failed (``bad``, first the given value) is bisected on the
        preview until ``close(good, bad)``, ``midpoint(good, bad)`` rounding toward ``good``;
        then ``good`` is verified at full rate, and on failure at most FULL_RATE_RETRIES
        ``safer`` values.
        """
        end = self.run(True, **changes(safe))
        if not end.passed:
            return _Outcome(None, safe, end, safe_end_fails=True)
        good, bad = safe, given
        while not close(good, bad):
            mid = midpoint(good, bad)
            if mid in (good, bad):
                break
            if self.run(True, **changes(mid)).passed:
                good = mid
            else:
                bad = mid
        previewed = value = good
        run = self.check(**changes(value))
        for _ in range(FULL_RATE_RETRIES):
            if run.passed:
                break
            # Where the full-rate run failed, the previews run from now on too; the next safer
            # value that passes them (or the last tried) is run at full rate.
            self.learn(run.checks, run.run.config.calibration.time_scale)
            step = safer(value)
            for _ in range(PREVIEW_RETRIES):
                if step is None or self.run(True, **changes(step)).passed:
                    break
                step = safer(step)
            if step is None:
                break
            value = step
            run = self.check(**changes(value))
        return _Outcome(value if run.passed else None, previewed, run, safe_end_fails=False)

    def _not_at_full_rate(self, option: str, what: str, outcome: _Outcome) -> Suggestion:
        """A value that passed the previews of where runs failed but not its check: on the whole
        log at the preview's rate (a long log's first step) or at the full rate."""
        where = (
            f"the {PREVIEW_RATE_HZ} Hz run of the whole log"
            if outcome.run.preview and not outcome.run.stretches
            else "the full-rate run"
        )
        return Suggestion(
            option,
            False,
            (),
            None,
            f"{what} passes the {PREVIEW_RATE_HZ} Hz preview of where runs failed but not {where}, "
            f"where {_failing(outcome.run)}",
        )

    def scale(self, argv: Sequence[str]) -> Suggestion:
        given = self.config.calibration.scale
        if given <= SCALE_MIN:
            return _skipped("--scale", f"the scale is already {given:g}, at or below {SCALE_MIN:g}")
        found = self.nearest(
            lambda s: {"scale": s},
            SCALE_MIN,
            given,
            lambda good, bad: _sig2(math.sqrt(good * bad), "down"),
            lambda good, bad: bad / good <= RATIO_TOLERANCE,
            lambda s: None if s <= SCALE_MIN else max(SCALE_MIN, _sig2(0.8 * s, "down")),
        )
        if found.safe_end_fails:
            return _skipped(
                "--scale",
                f"nothing passes at any scale down to {SCALE_MIN:g}: the hand's motion spans "
                f"{self.extent_m:.2f} m ({SCALE_MIN * self.extent_m:.2g} m at that scale) and still "
                f"fails {_failing(found.run)}",
            )
        if found.value is None:
            return self._not_at_full_rate("--scale", f"--scale {found.previewed:g}", found)
        return _passing(
            "--scale",
            argv,
            ("--scale", f"{found.value:g}"),
            f"the largest scale that passes is about {found.value:g} (given {given:g}): the hand's "
            f"motion, {self.extent_m:.2f} m across, becomes {found.value * self.extent_m:.2f} m",
            found.run,
        )

    def rotation(self, argv: Sequence[str]) -> Suggestion:
        cal = self.config.calibration
        if cal.orientation == "off":
            return _skipped("--rotation-scale", "the orientation is off: there is no rotation to scale")
        turn = self.turn_deg
        if turn < 1.0:
            return _skipped("--rotation-scale", f"the hand turns only {turn:.1f} deg")
        mode = "yaw" if cal.orientation == "yaw" else "scaled"
        found = self.nearest(
            lambda r: {"orientation": mode, "rotation_scale": r},
            0.0,
            cal.rotation_scale,
            lambda good, bad: _step_down((good + bad) / 2),
            lambda good, bad: bad - good <= ROTATION_TOLERANCE + 1e-9,
            lambda r: None if r <= 0.0 else _step_down(r - ROTATION_TOLERANCE),
        )
        if found.safe_end_fails:
            return _skipped(
                "--rotation-scale",
                f"nothing passes even without the hand's rotation (--rotation-scale 0; the hand turns up "
                f"to {turn:.0f} deg): the positions alone fail: {_failing(found.run)}",
            )
        if found.value is None:
            return self._not_at_full_rate("--rotation-scale", f"--rotation-scale {found.previewed:g}", found)
        what = (
            "without the hand's rotation (the tool holds its home orientation)"
            if found.value == 0.0
            else f"with {100 * found.value:.0f} % of the hand's rotation angle"
        )
        return _passing(
            "--rotation-scale",
            argv,
            ("--orientation", mode, "--rotation-scale", f"{found.value:g}"),
            f"passes {what}; the hand turns up to {turn:.0f} deg, the tool {found.value * turn:.0f} deg",
            found.run,
        )

    def time(self, argv: Sequence[str]) -> Suggestion:
        given = self.config.calibration.time_scale
        if self.inspection.contents.format in UPSAMPLED_FORMATS:
            return _skipped("--time-scale", "the input is already up-sampled: replay the original log slower")
        if given >= TIME_SCALE_MAX:
            return _skipped("--time-scale", f"the replay is already {given:g}x slower")
        speed = self.speed_m_s
        found = self.nearest(
            lambda f: {"time_scale": f},
            TIME_SCALE_MAX,
            given,
            lambda good, bad: _sig2(math.sqrt(good * bad), "up"),
            lambda good, bad: good / bad <= RATIO_TOLERANCE,
            lambda f: None if f >= TIME_SCALE_MAX else min(TIME_SCALE_MAX, _sig2(1.25 * f, "up")),
        )
        if found.safe_end_fails:
            return _skipped(
                "--time-scale",
                f"nothing passes even {TIME_SCALE_MAX:g}x slower (the input's peak speed {speed:.2f} m/s "
                f"becomes {speed / TIME_SCALE_MAX:.2f} m/s): speed is not what fails: {_failing(found.run)}",
            )
        if found.value is None:
            return self._not_at_full_rate("--time-scale", f"--time-scale {found.previewed:g}", found)
        return _passing(
            "--time-scale",
            argv,
            ("--time-scale", f"{found.value:g}"),
            f"passes replayed {found.value:g}x slower: the input's peak speed {speed:.2f} m/s becomes "
            f"{speed / found.value:.2f} m/s",
            found.run,
        )

    def placement(self, argv: Sequence[str]) -> Suggestion:
        cal = self.config.calibration
        if cal.place == "auto":
            return _skipped("--place", "--place auto is already in force")
        if cal.mode != "relative":
            return _skipped("--place", "--place auto needs relative mode")
        # Placed once: every run of the check gets the placement --place auto would choose.
        placed = place(self.inspection.stream, self.robot, dataclasses.replace(cal, place="auto"))
        changes = {f.name: getattr(placed.calibration, f.name) for f in dataclasses.fields(cal)}
        run = self.check(**changes)
        found = placed.finding()
        lines = tuple(found.details["config"])
        where = (
            f"the tracker turned {found.details['yaw_deg']:g} deg about the vertical and the motion's "
            f"anchor at home + {found.details['anchor_offset']} m"
        )
        if not run.passed:
            return Suggestion(
                "--place", False, (), None, f"--place auto ({where}) still fails: {_failing(run)}", lines
            )
        return dataclasses.replace(
            _passing("--place", argv, ("--place", "auto"), f"passes with {where}", run), config_lines=lines
        )

    def home(self, argv: Sequence[str]) -> tuple[Suggestion, ...]:
        """The best conditioned home, when the home in force is near a singularity (above the
        singularity check's warning level) and was not chosen that way already."""
        warn = self.config.checks.singularity_warn
        if (
            self.robot.home_from.startswith("chosen")
            or condition_number(self.robot, self.robot.q_home) <= warn
        ):
            return ()
        arm = with_conditioned_home(self.robot)
        values = ",".join(f"{x:g}" for x in arm.q_home)
        run = self.check(arm=arm)
        if not run.passed:
            return (_skipped("--home", f"the best conditioned home ({values}) still fails: {_failing(run)}"),)
        message = f"passes from a well-conditioned home ({values}) instead of the near-singular one given"
        return (_passing("--home", argv, ("--home", values), message, run),)

    def up(self, argv: Sequence[str], axis: str) -> Suggestion:
        """The other vertical axis, which the log suggests (:func:`_suggested_up`)."""
        run = self.check(up=axis)
        if not run.passed:
            return _skipped("--up", f"read {axis}-up, as the log suggests, it still fails: {_failing(run)}")
        return _passing("--up", argv, ("--up", axis), f"passes read {axis}-up, as the log suggests", run)

    def combined(self, argv: Sequence[str]) -> Suggestion:
        """The scale, the rotation scale and the slow-down moved together toward their safe ends:
        one parameter λ ∈ [0, 1] (0 as given, 1 all at the safe end; geometric for the scale and
        the slow-down, linear for the rotation scale), bisected for the smallest λ that passes."""
        cal = self.config.calibration
        rotation = cal.orientation != "off" and self.turn_deg >= 1.0
        mode = "yaw" if cal.orientation == "yaw" else "scaled"
        slower = self.inspection.contents.format not in UPSAMPLED_FORMATS and cal.time_scale < TIME_SCALE_MAX

        def setting(lam: float) -> dict[str, Any]:
            out: dict[str, Any] = {}
            if cal.scale > SCALE_MIN:
                out["scale"] = max(SCALE_MIN, _sig2(cal.scale * (SCALE_MIN / cal.scale) ** lam, "down"))
            if rotation:
                out["orientation"] = mode
                out["rotation_scale"] = _step_down(cal.rotation_scale * (1.0 - lam))
            if slower:
                f = cal.time_scale * (TIME_SCALE_MAX / cal.time_scale) ** lam
                out["time_scale"] = min(TIME_SCALE_MAX, _sig2(f, "up"))
            return out

        found = self.nearest(
            setting,
            1.0,
            0.0,
            lambda good, bad: math.ceil((good + bad) / 2 * _LAMBDA_STEPS) / _LAMBDA_STEPS,
            lambda good, bad: good - bad <= 1.0 / _LAMBDA_STEPS + 1e-9,
            lambda lam: None if lam >= 1.0 else min(1.0, lam + 2.0 / _LAMBDA_STEPS),
        )
        if found.safe_end_fails:
            return _skipped(
                "combined",
                f"nothing passes even with all of them at once ({_describe(setting(1.0))}): "
                f"{_failing(found.run)}",
            )
        if found.value is None:
            return self._not_at_full_rate("combined", _describe(setting(found.previewed)), found)
        chosen = setting(found.value)
        options: tuple[str, ...] = ()
        for key, flag in _FLAGS.items():
            if key in chosen:
                options += (flag, f"{chosen[key]:g}" if isinstance(chosen[key], float) else str(chosen[key]))
        return _passing(
            "combined",
            argv,
            options,
            f"no setting passes alone, together they do: {_describe(chosen)}",
            found.run,
        )


@dataclass(frozen=True)
class _Trial:
    """One run of the search and the checks it is judged on (a preview: all but
    :data:`RATE_BOUND_CHECKS`), and how many stretches of the log it ran (0: all of it)."""

    run: VerifySummary
    checks: tuple[Check, ...]
    preview: bool = False
    stretches: int = 0
    #: What a passing full-rate check covered, for the suggestion (:meth:`_Search.check`).
    checked: str = ""

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


@dataclass(frozen=True)
class _Outcome:
    """What :meth:`_Search.nearest` found: the value that passed at full rate (or None), the
    value the preview chose, the last run (at full rate, or the preview of the safe end), and
    whether the safe end already failed the preview."""

    value: float | None
    previewed: float
    run: _Trial
    safe_end_fails: bool


def _suggested_up(inspection: Inspection, config: VerifyConfig) -> str | None:
    """The other vertical axis, when the positions suggest it (``vertical_axis``) or the reader
    says the file is Y-up (``y_up``, OptiTrack Motive) and the run read it z-up."""
    hint = vertical_axis_finding(inspection.stream, config.calibration)
    if hint is not None:
        return str(hint.details["suggested_up"])
    declared = any(f.code == "y_up" for f in inspection.findings)
    return "y" if declared and config.calibration.up == "z" else None


def _whole_log(rate_hz: float) -> str:
    return f"checked on the whole log at {rate_hz:g} Hz"


def _skipped(option: str, why: str) -> Suggestion:
    return Suggestion(option, False, (), None, why)


def _passing(
    option: str, argv: Sequence[str], options: tuple[str, ...], message: str, trial: _Trial
) -> Suggestion:
    """A setting that passed ``trial``, the check of :meth:`_Search.check`."""
    command = shlex.join(with_options(argv, options))
    return Suggestion(option, True, options, command, message, checked=trial.checked)


def _step_down(r: float) -> float:
    """A rotation scale rounded down to a multiple of ROTATION_TOLERANCE (0.05)."""
    return round(math.floor(max(r, 0.0) / ROTATION_TOLERANCE + 1e-9) * ROTATION_TOLERANCE, 2)


#: Steps of λ in the combined search (its resolution is 1/16).
_LAMBDA_STEPS = 16
_FLAGS = {
    "scale": "--scale",
    "orientation": "--orientation",
    "rotation_scale": "--rotation-scale",
    "time_scale": "--time-scale",
}


def _describe(setting: dict[str, Any]) -> str:
    """``scale 0.35, 60 % of the rotation angle, 2.1x slower``."""
    parts = []
    if "scale" in setting:
        parts.append(f"scale {setting['scale']:g}")
    if "rotation_scale" in setting:
        parts.append(f"{100 * setting['rotation_scale']:.0f} % of the rotation angle")
    if "time_scale" in setting:
        parts.append(f"{setting['time_scale']:g}x slower")
    return ", ".join(parts)
