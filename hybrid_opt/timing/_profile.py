"""The verified actuator profile of a path: times (s), legs (mm), speeds (mm/s),
accelerations (mm/s^2) and, with a jerk limit, jerks (mm/s^3) at every control period.

Both the TOPP-RA stage (:func:`hybrid_opt.timing._time_optimal.time_optimal_profile`) and
the jerk stage (:mod:`hybrid_opt.timing._jerk`) return a :class:`Profile`; its
:meth:`~Profile.table` is the rows of ``<method>_profile.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Profile"]


@dataclass(frozen=True)
class Profile:
    """A verified time-optimal actuator profile.

    Attributes
    ----------
    t : np.ndarray, shape (K,)
        Times, s (one per control period, and the final instant).
    u : np.ndarray, shape (K,)
        Path parameter at those times.
    legs, speeds, accels : np.ndarray, shape (K, 9)
        mm, mm/s, mm/s^2 (exact time derivatives of the legs).
    duration_s : float
    duration_naive_s : float
        Shortest duration of the paper's time law u = t / T meeting both limits.
    duration_lower_bound_s : float
        The speed-limit bound: integral of max_i |dl_i/du| / v_max_i.
    time_stretch : float
        The profile's duration over TOPP-RA's (``duration_toppra_s``): what the correction
        of the constant-acceleration law (local, or the uniform stretch it falls back on,
        see ``time_correction``) cost; 1.0 when none was needed. For a jerk-limited
        profile, the jerk stage's own uniform stretch (:mod:`hybrid_opt.timing._jerk`).
    max_speed_ratio, max_accel_ratio : float
        Largest |v| / v_max and |a| / a_max found (control periods and the dense grid).
    max_leg_error : float
        Largest distance of a profile leg from the certified path's leg at the same u, mm.
    replay_position_error, replay_angle_error : float
        Largest end-effector error of the forward-kinematics replay, mm and rad.
    toppra_time_s : float
    jerks : np.ndarray, shape (K, 9), or None
        mm/s^3, when a jerk limit is set (the jerk stage, :mod:`hybrid_opt.timing._jerk`).
    duration_jerk_free_s : float or None
        TOPP-RA's duration without the jerk limit (s), when one is set.
    max_jerk_ratio : float or None
        Largest |j| / j_max found (control periods and the dense grid).
    jerk_time_s : float or None
        Time of the jerk stage (NLP build, solve and verification), s.
    jerk_info : dict or None
        The jerk NLP's IPOPT status, iterations, build and solve times and grid intervals.
    duration_toppra_s : float or None
        TOPP-RA's duration, before the correction of its law.
    time_correction : str
        How TOPP-RA's law was made to honour the limits between its grid points: ``"none"``
        (it did), ``"local"`` (sdot lowered around the grid intervals over a limit only)
        or ``"uniform"`` (the local correction did not converge: the whole law stretched).
    corrected_intervals : int
        Grid intervals of TOPP-RA's law whose sdot changed at either knot.
    correction_rounds : int
        Rounds of the correction loop (each one a check of the whole law).
    evaluated_points : int
        Points of the path at which the legs' derivatives were evaluated, each once: the
        reference durations' sampling, TOPP-RA's grid, the dense check and the control
        periods.
    forces : np.ndarray, shape (K, 9), or None
        The legs' forces under the moving load at the rows, N (compression positive), where
        the robot has force limits.
    max_dynamic_force_ratio : float or None
        Largest ``|f| / f_max`` found along the motion (the rows and the law's knots).
    force_stretch : float or None
        The uniform slowing of the time law that the force limits needed (1.0: none).
    engine : str
        The TOPP-RA that timed it (``timing.engine``): ``"native"`` (numpy) or ``"toppra"``
        (the library); in the summary as ``timing_engine`` when it is ``"toppra"``.
    """

    t: np.ndarray
    u: np.ndarray
    legs: np.ndarray
    speeds: np.ndarray
    accels: np.ndarray
    duration_s: float
    duration_naive_s: float
    duration_lower_bound_s: float
    time_stretch: float
    max_speed_ratio: float
    max_accel_ratio: float
    max_leg_error: float
    replay_position_error: float
    replay_angle_error: float
    toppra_time_s: float
    jerks: np.ndarray | None = None
    duration_jerk_free_s: float | None = None
    max_jerk_ratio: float | None = None
    jerk_time_s: float | None = None
    jerk_info: dict | None = None
    duration_toppra_s: float | None = None
    time_correction: str = "none"
    corrected_intervals: int = 0
    correction_rounds: int = 0
    evaluated_points: int = 0
    forces: np.ndarray | None = None
    max_dynamic_force_ratio: float | None = None
    force_stretch: float | None = None
    engine: str = "native"

    def table(self) -> np.ndarray:
        """The rows of ``<method>_profile.csv``: t, u, l1..l9, v1..v9, a1..a9 (then j1..j9
        when the profile has jerks, and f1..f9 when it has forces)."""
        cols = [self.t, self.u, self.legs, self.speeds, self.accels]
        cols += [x for x in (self.jerks, self.forces) if x is not None]
        return np.column_stack(cols)

    def summary(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "duration_naive_s": self.duration_naive_s,
            "duration_lower_bound_s": self.duration_lower_bound_s,
            "time_stretch": self.time_stretch,
            "max_speed_ratio": self.max_speed_ratio,
            "max_accel_ratio": self.max_accel_ratio,
            "max_leg_error_mm": self.max_leg_error,
            "replay_position_error_mm": self.replay_position_error,
            "replay_angle_error_rad": self.replay_angle_error,
            "profile_rows": len(self.t),
            "toppra_time_s": self.toppra_time_s,
            "duration_toppra_s": self.duration_toppra_s,
            "time_correction": self.time_correction,
            "corrected_intervals": self.corrected_intervals,
            "correction_rounds": self.correction_rounds,
            **({} if self.engine == "native" else {"timing_engine": self.engine}),
            **(
                {}
                if self.jerks is None
                else {
                    "duration_jerk_free_s": self.duration_jerk_free_s,
                    "max_jerk_ratio": self.max_jerk_ratio,
                    "jerk_time_s": self.jerk_time_s,
                    "jerk": self.jerk_info,
                }
            ),
            **(
                {}
                if self.forces is None
                else {
                    "max_dynamic_force_ratio": self.max_dynamic_force_ratio,
                    "force_stretch": self.force_stretch,
                }
            ),
        }
