"""Robot reaction time, deceleration and sensor detection time (NISTIR 7851, Appendix B).

Appendix B estimates three SSM parameters from where the robot comes to rest after a stop signal:

* Robot parameters, from a beam-break sensor (detection time ~0). With the speed ratio ``i = V/V100``
  the rest position along the path is quadratic in ``i``::

      P_s,i = c0 - c1*i - c2*i**2,   c1 = V100*t_r,   c2 = V100**2/(2a)

  so ``t_r = c1/V100`` and ``a = V100**2/(2*c2)``.
* Sensor detection time, from the same test with the SSM sensor. The difference of rest positions
  (SSM sensor minus beam break) is linear in the robot speed and its slope is ``t_d``.
* One-sided confidence bounds by the appendix's rule ``CI = f(c + CI_c) - f(c)``. ``CI_c`` is the
  coefficient's standard error times a Student-t quantile with the regression's degrees of freedom.
  The bound is added to ``c1`` (t_r) and to the slope (t_d), which gives the largest times. It is also
  added to ``c2``, which gives the smallest deceleration.

Units: the code works in SI units (m, s). The coefficients ``c1`` and ``c2`` are in metres per unit
*fraction* ``i``. Table 2 of the report prints them in millimetres per *percent*
(``c1 = 2.26 mm/%`` means 226 mm per unit ratio; ``c2 = 0.04 mm/%²`` means 400 mm). That is the only
way ``t_r = c1/V100`` gives 0.113 s and ``a = V100²/2c2`` gives 5000 mm/s² from the printed values.
:func:`reproduce_table2` works out which regression conventions reproduce which printed numbers and
reports how far off each one is.

``fit_robot_parameters`` and ``fit_detection_time`` are pure and unit-agnostic beyond SI. They are meant
for simulated stop tests as well as for Table 1. The lead adds the simulated experiment as another
``--mode``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses as dc
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

TABLE1_CSV = Path(__file__).resolve().parent / "data" / "nistir7851_table1.csv"

# Table 2 of NISTIR 7851 as printed (report units: mm, mm/s, %, s).
PRINTED_TABLE2: dict[str, float] = {
    "c0_mm": 628.2,
    "c1_mm_per_pct": 2.26,
    "c2_mm_per_pct2": 0.04,
    "v100_mm_s": 2000.0,
    "t_d_s": 0.251,
    "t_d_ci_s": 0.018,
    "t_r_s": 0.113,
    "t_r_ci_s": 0.019,
    "a_mm_s2": 5000.0,
    "a_ci_mm_s2": -450.0,
    "confidence": 0.999,
}


# ---------------------------------------------------------------------------------------------
# Regression primitives
# ---------------------------------------------------------------------------------------------


@dc.dataclass(frozen=True)
class PolyRegression:
    """Ordinary least squares ``y = sum_k coef[k] * x**k`` with classical standard errors."""

    coef: tuple[float, ...]
    stderr: tuple[float, ...]
    dof: int
    n: int
    residual_std: float

    def predict(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return sum(c * x**k for k, c in enumerate(self.coef))


def poly_regression(x: Any, y: Any, degree: int, *, intercept: bool = True) -> PolyRegression:
    """Fits a polynomial by least squares and returns coefficients in increasing powers.

    Rows where x or y is NaN are dropped. With ``intercept=False`` the constant term is fixed at 0
    (its standard error is reported as 0). Standard errors are ``sqrt(diag(s² (XᵀX)⁻¹))`` with
    ``s² = RSS/(n - p)``.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y differ in length: {x.shape} vs {y.shape}")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    powers = list(range(0 if intercept else 1, degree + 1))
    p = len(powers)
    n = x.size
    if n <= p:
        raise ValueError(f"need more than {p} finite points for a degree-{degree} fit, got {n}")
    X = np.column_stack([x**k for k in powers])
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    dof = n - p
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.pinv(X.T @ X)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    coef = np.zeros(degree + 1)
    stderr = np.zeros(degree + 1)
    coef[powers] = beta
    stderr[powers] = se
    return PolyRegression(
        coef=tuple(float(c) for c in coef),
        stderr=tuple(float(s) for s in stderr),
        dof=dof,
        n=n,
        residual_std=math.sqrt(s2),
    )


def t_quantile(confidence: float, dof: int, sided: str = "one") -> float:
    """The Student-t multiplier for a confidence bound.

    ``sided="one"``: ``t.ppf(confidence, dof)``, the one-sided bound Appendix B asks for.
    ``sided="two"``: ``t.ppf(1 - (1-confidence)/2, dof)``, the half-width of a two-sided interval.
    Spreadsheet regression tools report this one when they are asked for a "99.9 % confidence level".
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if sided == "one":
        q = confidence
    elif sided == "two":
        q = 1.0 - (1.0 - confidence) / 2.0
    else:
        raise ValueError(f"sided must be 'one' or 'two', got {sided!r}")
    return float(stats.t.ppf(q, dof))


# ---------------------------------------------------------------------------------------------
# Parameter fits
# ---------------------------------------------------------------------------------------------


@dc.dataclass(frozen=True)
class RobotReactionFit:
    """Robot reaction time and deceleration from a quadratic fit of stop position versus speed ratio.

    The fitted model is ``y = intercept + direction*(c1*i + c2*i**2)``, with ``i = V/V100``, positions
    in metres, and ``c1``, ``c2`` the report's (positive) coefficients. ``direction`` is -1 when the
    positions follow the report's P_s convention (the rest position moves back as speed rises). It is
    +1 for Table 1's normalised positions, which grow with speed.
    """

    v100: float  # m/s
    intercept: float  # m, in the data's own coordinate
    c1: float  # m per unit ratio  (= V100 * t_r)
    c2: float  # m per unit ratio² (= V100² / 2a)
    intercept_se: float
    c1_se: float
    c2_se: float
    direction: int
    n: int
    dof: int
    residual_std: float  # m
    confidence: float
    sided: str
    t_multiplier: float
    reaction_time: float  # s
    reaction_time_ci: float  # s, added (upper bound = t_r + ci)
    deceleration: float  # m/s²
    deceleration_ci: float  # m/s², negative (lower bound = a + ci)

    @property
    def c1_ci(self) -> float:
        return self.t_multiplier * self.c1_se

    @property
    def c2_ci(self) -> float:
        return self.t_multiplier * self.c2_se

    @property
    def reaction_time_upper(self) -> float:
        return self.reaction_time + self.reaction_time_ci

    @property
    def deceleration_lower(self) -> float:
        return self.deceleration + self.deceleration_ci

    def stopping_distance(self, speed: Any) -> np.ndarray:
        """The fitted robot stopping distance ``V*t_r + V²/2a`` (m) at speed(s) V (m/s)."""
        i = np.asarray(speed, dtype=float) / self.v100
        return self.c1 * i + self.c2 * i**2

    def predict(self, ratio: Any) -> np.ndarray:
        """The fitted stop position (data coordinate, m) at speed ratio(s) ``i``."""
        i = np.asarray(ratio, dtype=float)
        return self.intercept + self.direction * (self.c1 * i + self.c2 * i**2)

    def coefficients_report_units(self) -> dict[str, float]:
        """c1 in mm/% and c2 in mm/%², the units of the report's Table 2."""
        return {"c1_mm_per_pct": self.c1 * 1e3 / 100.0, "c2_mm_per_pct2": self.c2 * 1e3 / 1e4}

    def as_dict(self) -> dict[str, Any]:
        d = dc.asdict(self)
        d.update(
            c1_ci=self.c1_ci,
            c2_ci=self.c2_ci,
            reaction_time_upper=self.reaction_time_upper,
            deceleration_lower=self.deceleration_lower,
        )
        d.update(self.coefficients_report_units())
        return _json_clean(d)


@dc.dataclass(frozen=True)
class DetectionFit:
    """Sensor detection time: the slope of a linear fit of the (sensor - beam-break) stop position
    difference versus robot speed."""

    detection_time: float  # s (slope)
    detection_time_ci: float  # s, added (upper bound = t_d + ci)
    intercept: float  # m (difference of the event positions)
    detection_time_se: float
    intercept_se: float
    n: int
    dof: int
    residual_std: float  # m
    confidence: float
    sided: str
    t_multiplier: float

    @property
    def detection_time_upper(self) -> float:
        return self.detection_time + self.detection_time_ci

    def predict(self, speed: Any) -> np.ndarray:
        return self.intercept + self.detection_time * np.asarray(speed, dtype=float)

    def as_dict(self) -> dict[str, Any]:
        d = dc.asdict(self)
        d["detection_time_upper"] = self.detection_time_upper
        return _json_clean(d)


def fit_robot_parameters(
    speeds_mps_or_ratio: Any,
    stop_positions_m: Any,
    v100: float,
    *,
    speed_unit: str = "mps",
    confidence: float = 0.999,
    sided: str = "one",
    intercept: bool = True,
) -> RobotReactionFit:
    """Fits ``t_r`` and ``a`` from beam-break (zero detection time) stop positions.

    Args:
      speeds_mps_or_ratio: the commanded speeds. ``speed_unit`` says whether they are in m/s
        (``"mps"``, divided by ``v100``), are the ratio ``i`` (``"ratio"``, 0..1) or are percentages
        (``"percent"``, 0..100). Percent input is divided by 100, so the fit and the parameters are the
        same as for ratio input.
      stop_positions_m: the rest positions along the path (m). Any constant offset is allowed. Either
        sign convention works (see :class:`RobotReactionFit`), and NaN rows are dropped.
      v100: the full (100 %) speed in m/s, measured separately.
      confidence, sided: the coefficient confidence bound (default: one-sided 0.999, as in App. B).
      intercept: fit the constant term (default). Set it to False only if the positions are known to
        be 0 at zero speed.
    """
    if not v100 > 0:
        raise ValueError(f"v100 must be positive, got {v100}")
    x = np.asarray(speeds_mps_or_ratio, dtype=float)
    if speed_unit == "mps":
        ratio = x / v100
    elif speed_unit == "ratio":
        ratio = x
    elif speed_unit == "percent":
        ratio = x / 100.0
    else:
        raise ValueError(f"speed_unit must be 'mps', 'ratio' or 'percent', got {speed_unit!r}")
    reg = poly_regression(ratio, stop_positions_m, 2, intercept=intercept)
    b0, b1, b2 = reg.coef
    # Pick the sign convention from the fitted stopping distance at full speed.
    direction = 1 if (b1 + b2) >= 0 else -1
    c1, c2 = direction * b1, direction * b2
    tm = t_quantile(confidence, reg.dof, sided)
    ci1, ci2 = tm * reg.stderr[1], tm * reg.stderr[2]

    def f_tr(c: float) -> float:
        return c / v100

    def f_a(c: float) -> float:
        return v100**2 / (2.0 * c) if c > 0 else math.inf

    t_r = f_tr(c1)
    a = f_a(c2)
    return RobotReactionFit(
        v100=float(v100),
        intercept=b0,
        c1=c1,
        c2=c2,
        intercept_se=reg.stderr[0],
        c1_se=reg.stderr[1],
        c2_se=reg.stderr[2],
        direction=direction,
        n=reg.n,
        dof=reg.dof,
        residual_std=reg.residual_std,
        confidence=confidence,
        sided=sided,
        t_multiplier=tm,
        reaction_time=t_r,
        reaction_time_ci=f_tr(c1 + ci1) - t_r,
        deceleration=a,
        deceleration_ci=f_a(c2 + ci2) - a,
    )


def fit_detection_time(
    speeds: Any,
    sensor_minus_beam_m: Any,
    *,
    confidence: float = 0.999,
    sided: str = "one",
) -> DetectionFit:
    """Fits ``t_d`` as the slope of ``P_T,s - P_R,s = t_d*V + (P_T,e - P_R,e)`` (App. B).

    Args:
      speeds: robot speeds in m/s.
      sensor_minus_beam_m: rest position with the SSM sensor minus rest position with the beam break
        at the same speed (m). NaN rows are dropped.
    """
    reg = poly_regression(speeds, sensor_minus_beam_m, 1)
    tm = t_quantile(confidence, reg.dof, sided)
    slope = reg.coef[1]
    ci = tm * reg.stderr[1]  # f(c) = c, so f(c + CI) - f(c) = CI
    return DetectionFit(
        detection_time=slope,
        detection_time_ci=ci,
        intercept=reg.coef[0],
        detection_time_se=reg.stderr[1],
        intercept_se=reg.stderr[0],
        n=reg.n,
        dof=reg.dof,
        residual_std=reg.residual_std,
        confidence=confidence,
        sided=sided,
        t_multiplier=tm,
    )


# ---------------------------------------------------------------------------------------------
# Table 1 / Table 2
# ---------------------------------------------------------------------------------------------


@dc.dataclass(frozen=True)
class Table1:
    """NISTIR 7851 Table 1, converted to SI on load. NaN marks the cells the report leaves empty."""

    speed_mps: np.ndarray
    speed_pct: np.ndarray  # as printed (integer percent, rounded: 37.5 -> 38, ...)
    beam_break_m: np.ndarray
    sensor_m: np.ndarray


def load_table1(path: str | Path | None = None) -> Table1:
    path = Path(path) if path is not None else TABLE1_CSV
    cols: dict[str, list[float]] = {}
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            for k, val in row.items():
                cols.setdefault(k, []).append(float(val) if val.strip() else math.nan)
    arr = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    return Table1(
        speed_mps=arr["speed_mm_s"] * 1e-3,
        speed_pct=arr["speed_pct"],
        beam_break_m=arr["beam_break_stop_position_mm"] * 1e-3,
        sensor_m=arr["sensor_stop_position_mm"] * 1e-3,
    )


def _robot_variant(
    name: str, description: str, fit: RobotReactionFit, report_c0_mm: float | None = None
) -> dict[str, Any]:
    cu = fit.coefficients_report_units()
    return {
        "name": name,
        "description": description,
        "c0_mm": report_c0_mm,
        "c1_mm_per_pct": cu["c1_mm_per_pct"],
        "c2_mm_per_pct2": cu["c2_mm_per_pct2"],
        "t_r_s": fit.reaction_time,
        "t_r_ci_s": fit.reaction_time_ci,
        "a_mm_s2": fit.deceleration * 1e3,
        "a_ci_mm_s2": fit.deceleration_ci * 1e3,
        "dof": fit.dof,
        "t_multiplier": fit.t_multiplier,
        "confidence": fit.confidence,
        "sided": fit.sided,
        "fit": fit.as_dict(),
    }


def _detection_variant(name: str, description: str, fit: DetectionFit) -> dict[str, Any]:
    return {
        "name": name,
        "description": description,
        "t_d_s": fit.detection_time,
        "t_d_ci_s": fit.detection_time_ci,
        "dof": fit.dof,
        "t_multiplier": fit.t_multiplier,
        "confidence": fit.confidence,
        "sided": fit.sided,
        "fit": fit.as_dict(),
    }


def reproduce_table2(
    path: str | Path | None = None, *, confidence: float = 0.999, sided: str = "one"
) -> dict[str, Any]:
    """Recomputes Table 2 from Table 1 under several conventions and compares with the print.

    ``primary`` is the convention the report describes: regressor = the printed Speed (%) column, all
    12 rows, one-sided ``confidence`` bound; for t_d the Table 1 sensor column is read as the
    P_T,s - P_R,s difference (see ``notes``). ``*_variants`` list the alternatives, and
    ``comparison`` gives, for each Table 2 entry, the printed value, the primary value, their
    difference and the likely cause.
    """
    tb = load_table1(path)
    v100 = 2.0  # m/s: Table 2's V100 (also Table 1's 100 % row)
    bb = tb.beam_break_m

    # The report's sign convention for the quadratic (P_s,i = c0 - c1 i - c2 i²). Table 1 is
    # normalised so that the zero-speed stop is 0 and positions grow with speed. Putting the origin
    # at the measured full-speed stop (P_s,100 = 0) gives P = y_100 - y. Only c0 depends on this choice.
    y100 = float(bb[np.nanargmax(tb.speed_pct)])
    p_report = y100 - bb

    def robot(ratio_kind: str, conf: float, sd: str) -> tuple[RobotReactionFit, float]:
        if ratio_kind == "pct":
            x, unit = tb.speed_pct, "percent"
        else:
            x, unit = tb.speed_mps, "mps"
        fit = fit_robot_parameters(x, p_report, v100, speed_unit=unit, confidence=conf, sided=sd)
        return fit, fit.intercept * 1e3

    prim, prim_c0 = robot("pct", confidence, sided)
    variants = [
        _robot_variant(
            "pct_column",
            f"regressor = printed Speed (%) column / 100, all 12 rows, {sided}-sided {confidence}",
            prim,
            prim_c0,
        )
    ]
    for kind, conf, sd, desc in (
        ("exact", confidence, sided, "regressor = Speed (mm/s) / V100 (exact 0.375, 0.625, 0.875)"),
        ("exact", confidence, "two", "exact ratio, two-sided interval (t at 1-(1-p)/2)"),
        ("pct", confidence, "two", "printed % column, two-sided interval"),
    ):
        f, c0 = robot(kind, conf, sd)
        variants.append(
            _robot_variant(
                f"{'exact_ratio' if kind == 'exact' else 'pct_column'}_{sd}_sided",
                f"{desc}, {sd}-sided {conf}",
                f,
                c0,
            )
        )
    # t_r and a computed from the printed (rounded) coefficients.
    p = PRINTED_TABLE2
    printed_coef = {
        "name": "printed_coefficients",
        "description": "t_r = 100*c1/V100 and a = V100²/(2*1e4*c2) from the printed c1, c2 (mm, %)",
        "t_r_s": p["c1_mm_per_pct"] * 100.0 / p["v100_mm_s"],
        "a_mm_s2": p["v100_mm_s"] ** 2 / (2.0 * p["c2_mm_per_pct2"] * 1e4),
    }

    # Detection time. Read literally (sensor column minus beam-break column), Table 1 has no
    # detection-time signal at all. The sensor column by itself is the linear one, with slope ~t_d.
    ok = np.isfinite(tb.sensor_m)
    det_col = fit_detection_time(
        tb.speed_mps[ok], tb.sensor_m[ok], confidence=confidence, sided=sided
    )
    det_col2 = fit_detection_time(
        tb.speed_mps[ok], tb.sensor_m[ok], confidence=confidence, sided="two"
    )
    det_lit = fit_detection_time(
        tb.speed_mps[ok], tb.sensor_m[ok] - bb[ok], confidence=confidence, sided=sided
    )
    det_variants = [
        _detection_variant(
            "sensor_column_as_difference",
            "Table 1 sensor column read as P_T,s - P_R,s (normalised), 10 rows, linear with intercept",
            det_col,
        ),
        _detection_variant("sensor_column_two_sided", "as above, two-sided interval", det_col2),
        _detection_variant(
            "literal_sensor_minus_beam",
            "sensor column minus beam-break column at the same speed (10 rows)",
            det_lit,
        ),
    ]
    # The check that settles the reading: if the sensor column were the total rest position with the
    # SSM sensor, it would be V*(t_d + t_r) + V²/2a.
    v_chk = 1.5
    total_pred_mm = 1e3 * (v_chk * (p["t_d_s"] + p["t_r_s"]) + v_chk**2 / (2 * p["a_mm_s2"] * 1e-3))
    diff_pred_mm = 1e3 * v_chk * p["t_d_s"]
    sensor_at_chk = float(tb.sensor_m[np.isclose(tb.speed_mps, v_chk)][0] * 1e3)

    prim_v = variants[0]
    exact2 = next(v for v in variants if v["name"] == "exact_ratio_two_sided")

    def row(param: str, printed: float, computed: float, unit: str, why: str) -> dict[str, Any]:
        return {
            "parameter": param,
            "printed": printed,
            "computed": computed,
            "difference": computed - printed,
            "relative": (computed - printed) / printed if printed else math.nan,
            "unit": unit,
            "why": why,
        }

    comparison = [
        row(
            "c0",
            p["c0_mm"],
            prim_c0,
            "mm",
            "c0 carries no parameter; it depends on the origin of the raw (unpublished) positions. "
            "Table 1 is normalised; here the origin is the measured full-speed stop (P_s,100 = 0). "
            "The printed c's give c0 - c1 - c2 = P_s,100 = 2.2 mm, so the report's origin differs.",
        ),
        row(
            "c1",
            p["c1_mm_per_pct"],
            prim_v["c1_mm_per_pct"],
            "mm/%",
            "No Table 1 convention gives exactly 2.26. The printed Speed (%) column gives 2.28 and "
            "the exact ratio gives 2.35. The report probably fitted the raw repeated stops, not the "
            "averaged and normalised Table 1; the gap is well inside the 1-sigma error of c1.",
        ),
        row(
            "c2",
            p["c2_mm_per_pct2"],
            prim_v["c2_mm_per_pct2"],
            "mm/%²",
            "Printed to one significant figure (0.04 means 0.035..0.045); consistent.",
        ),
        row(
            "t_r",
            p["t_r_s"],
            prim_v["t_r_s"],
            "s",
            "Table 2's t_r is exactly 100*c1/V100 with the printed c1 = 2.26. The gap is the c1 gap.",
        ),
        row(
            "t_r CI",
            p["t_r_ci_s"],
            prim_v["t_r_ci_s"],
            "s",
            f"The {sided}-sided {confidence} bound on the printed-% fit is wider. With the exact "
            f"speed ratio and a two-sided {confidence} interval, {exact2['t_r_ci_s']:+.4f} s comes "
            "out (t at 1-(1-p)/2, the 'confidence level' a spreadsheet regression reports). At "
            "p = 0.999 that is the printed +0.019 s.",
        ),
        row(
            "a",
            p["a_mm_s2"],
            prim_v["a_mm_s2"],
            "mm/s²",
            "Table 2's a is exactly V100²/(2*1e4*c2) with the printed, rounded c2 = 0.04.",
        ),
        row(
            "a CI",
            p["a_ci_mm_s2"],
            prim_v["a_ci_mm_s2"],
            "mm/s²",
            f"The exact ratio with a two-sided {confidence} interval gives "
            f"{exact2['a_ci_mm_s2']:+.1f} mm/s² (the printed -450 at p = 0.999). The {sided}-sided "
            f"{confidence} bound on the printed-% fit is wider.",
        ),
        row(
            "t_d",
            p["t_d_s"],
            det_col.detection_time,
            "s",
            "Reproduced (0.2505 s rounds to 0.251) by reading the sensor column as the difference "
            "P_T,s - P_R,s; sensor minus beam-break taken literally gives "
            f"{det_lit.detection_time:+.4f} s.",
        ),
        row(
            "t_d CI",
            p["t_d_ci_s"],
            det_col.detection_time_ci,
            "s",
            "Not reproducible from Table 1's 10 averaged rows under any standard quantile (the slope's "
            f"standard error is {det_col.detection_time_se:.4f} s, and +0.018 s would need a "
            "multiplier of about 1.2). The print probably came from the individual repetitions "
            "(more points, smaller standard error). Ours is conservative (wider).",
        ),
    ]

    notes = [
        (
            "Regressor: the speed ratio i (a fraction) and the position in metres internally. The report "
            "prints c1 and c2 in mm per percent (c1 = V100*t_r/100 mm/%, c2 = V100²/(2a)/1e4 mm/%²). "
            "With i as a fraction in mm, c1 = 226 and c2 = 400, which the printed t_r and a imply."
        ),
        (
            "The Speed (%) column is printed rounded (37.5 -> 38, 62.5 -> 63, 87.5 -> 88). The printed "
            "column is closer to the printed c1 (2.28 vs 2.26) than the exact ratio (2.35), so it is the "
            "primary convention. The exact ratio is what reproduces the printed CIs."
        ),
        (
            "Rows: all 12 rows, including the '1 mm/s, 0 %, 0.0' origin row, for the robot fit. The 10 "
            "rows with a sensor value are used for t_d (the report could not collect sensor data at "
            "1750 and 2000 mm/s)."
        ),
        (
            "Sensor column reading: at 1.5 m/s the total rest position with the SSM sensor would be "
            f"V(t_d+t_r)+V²/2a = {total_pred_mm:.0f} mm under Table 2, and t_d*V alone is "
            f"{diff_pred_mm:.0f} mm. Table 1 shows {sensor_at_chk:.1f} mm, so the column is the "
            "difference P_T,s - P_R,s (normalised), not the total."
        ),
        (
            "Confidence bounds follow App. B: CI = f(c + CI_c) - f(c), with CI_c = SE * t.ppf(q, dof). "
            "It is added to c1 and to the slope, and added to c2 (which lowers a)."
        ),
    ]
    return {
        "printed": dict(PRINTED_TABLE2),
        "v100_mps": v100,
        "confidence": confidence,
        "sided": sided,
        "primary": {
            "c0_mm": prim_c0,
            "c1_mm_per_pct": prim_v["c1_mm_per_pct"],
            "c2_mm_per_pct2": prim_v["c2_mm_per_pct2"],
            "t_r_s": prim.reaction_time,
            "t_r_ci_s": prim.reaction_time_ci,
            "a_mps2": prim.deceleration,
            "a_ci_mps2": prim.deceleration_ci,
            "t_d_s": det_col.detection_time,
            "t_d_ci_s": det_col.detection_time_ci,
        },
        "robot_variants": [printed_coef, *variants],
        "detection_variants": det_variants,
        "comparison": comparison,
        "notes": notes,
    }


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------


def _json_clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmt(x: Any, nd: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}g}" if isinstance(x, float) else str(x)


def comparison_table(result: dict[str, Any]) -> str:
    """A plain-text table of printed vs computed Table 2 values."""
    lines = [f"{'parameter':<8} {'printed':>10} {'computed':>11} {'diff':>10} {'rel':>8}  unit"]
    for r in result["comparison"]:
        lines.append(
            f"{r['parameter']:<8} {r['printed']:>10.4g} {r['computed']:>11.4g} "
            f"{r['difference']:>+10.3g} {100 * r['relative']:>+7.1f}%  {r['unit']}"
        )
    return "\n".join(lines)


def markdown_report(result: dict[str, Any]) -> str:
    out = ["# NISTIR 7851 Table 2 reproduction", ""]
    out += [
        "| parameter | printed | computed | difference | unit | likely why |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["comparison"]:
        out.append(
            f"| {r['parameter']} | {_fmt(r['printed'])} | {_fmt(r['computed'])} | "
            f"{r['difference']:+.3g} | {r['unit']} | {r['why']} |"
        )
    out += ["", "## Robot-parameter variants", ""]
    out += ["| variant | c1 (mm/%) | c2 (mm/%²) | t_r (s) | +CI (s) | a (mm/s²) | CI (mm/s²) |"]
    out += ["|---|---|---|---|---|---|---|"]
    for v in result["robot_variants"]:
        out.append(
            f"| {v['name']} | {_fmt(v.get('c1_mm_per_pct'))} | {_fmt(v.get('c2_mm_per_pct2'))} | "
            f"{_fmt(v.get('t_r_s'))} | {_fmt(v.get('t_r_ci_s'))} | {_fmt(v.get('a_mm_s2'))} | "
            f"{_fmt(v.get('a_ci_mm_s2'))} |"
        )
    out += [
        "",
        "## Detection-time variants",
        "",
        "| variant | t_d (s) | +CI (s) |",
        "|---|---|---|",
    ]
    for v in result["detection_variants"]:
        out.append(f"| {v['name']} | {_fmt(v['t_d_s'])} | {_fmt(v['t_d_ci_s'])} |")
    out += ["", "## Notes", ""] + [f"- {n}" for n in result["notes"]]
    return "\n".join(out) + "\n"


def plot_fits(result: dict[str, Any], path: str | Path, table1: str | Path | None = None) -> None:
    """Draws Table 1 with the fitted quadratic (beam break) and line (sensor) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tb = load_table1(table1)
    prim = next(v for v in result["robot_variants"] if v["name"] == "pct_column")
    fit = prim["fit"]
    det = result["detection_variants"][0]["fit"]
    p = result["printed"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    i = np.linspace(0.0, 1.0, 200)
    ax1.plot(tb.speed_pct, tb.beam_break_m * 1e3, "ko", label="Table 1 beam break")
    # The fit is in the report's convention P = y_100 - y; map it back to Table 1's coordinate.
    y100 = float(tb.beam_break_m[np.nanargmax(tb.speed_pct)])
    y_fit = y100 - (fit["intercept"] - (fit["c1"] * i + fit["c2"] * i**2))
    ax1.plot(
        100 * i,
        1e3 * y_fit,
        "b-",
        label=f"fit: t_r={fit['reaction_time']:.3f} s, a={fit['deceleration']:.2f} m/s²",
    )
    ax1.plot(
        100 * i,
        100 * p["c1_mm_per_pct"] * i + 1e4 * p["c2_mm_per_pct2"] * i**2,
        "r--",
        label="printed c1, c2",
    )
    ax1.set_xlabel("speed (% of V100)")
    ax1.set_ylabel("stop position past zero-speed stop (mm)")
    ax1.set_title("Robot parameters (beam break)")
    ax1.grid(True, alpha=0.4)
    ax1.legend(fontsize=8)
    ok = np.isfinite(tb.sensor_m)
    v = np.linspace(0.0, float(np.nanmax(tb.speed_mps[ok])), 50)
    ax2.plot(tb.speed_mps[ok] * 1e3, tb.sensor_m[ok] * 1e3, "ks", label="Table 1 sensor column")
    ax2.plot(
        v * 1e3,
        1e3 * (det["intercept"] + det["detection_time"] * v),
        "b-",
        label=f"fit: t_d={det['detection_time']:.3f} s (+{det['detection_time_ci']:.3f})",
    )
    ax2.set_xlabel("speed (mm/s)")
    ax2.set_ylabel("sensor - beam-break stop position (mm)")
    ax2.set_title("Sensor detection time")
    ax2.grid(True, alpha=0.4)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _run_table1(args: argparse.Namespace) -> dict[str, Any]:
    result = reproduce_table2(args.table1_csv, confidence=args.confidence, sided=args.sided)
    print(
        "NISTIR 7851 Table 2: printed vs recomputed from Table 1 "
        f"({args.sided}-sided {args.confidence}; regressor = printed Speed (%) column)"
    )
    print(comparison_table(result))
    for r in result["comparison"]:
        print(f"  {r['parameter']}: {r['why']}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table2.json").write_text(json.dumps(_json_clean(result), indent=2) + "\n")
        (out / "table2.md").write_text(markdown_report(result))
        plot_fits(result, out / "reaction_time.png", args.table1_csv)
        print(f"wrote {out / 'table2.json'}, {out / 'table2.md'}, {out / 'reaction_time.png'}")
    return result


# ---------------------------------------------------------------------------------------------
# Simulated App. B experiment (--mode sim): Method steps 1-13 in the Drake diagram
# ---------------------------------------------------------------------------------------------

SIM_SPEEDS_PCT = (5.0, 10.0, 15.0, 20.0, 25.0, 37.5, 50.0, 62.5, 75.0, 87.5, 100.0)
SIM_V100 = 2.0  # m/s: App. B's V100, also the rail joint's velocity limit
SIM_RAIL = (-2.1, 2.1)  # m: the rail's full 4.2 m travel
SIM_PLANE_X = 0.0  # m: where the beam crosses the rail (the sensor stand)
SIM_PHASE_WINDOW = 0.06  # s: random event phase, the common period of the 12 ms and 20 ms tasks
SIM_BASE_SCENARIO = "static_iso13855"


@dc.dataclass(frozen=True)
class StopRun:
    """One stop test: the commanded speed and where the robot came to rest (its own report)."""

    sensor: str  # "beam" (beam-break on a digital input) or "ssm" (the SSM sensor chain)
    speed: float  # m/s
    rep: int
    start_position: float  # m (rail)
    stop_position: float  # m (rail), from the robot's own position log
    stop_issue_time: float  # s, when the interface latched the pause (diagnostic)
    event_time: float  # s, when the robot passed the event position (diagnostic, from the plant)
    sim_seconds: float

    @property
    def issue_delay(self) -> float:
        """Event to latched pause, read from the simulation's internals (not used by the fits)."""
        return self.stop_issue_time - self.event_time


def stop_test_scenario(speed: float, start_position: float, sensor: str, *,
                       base: str = SIM_BASE_SCENARIO, plane: float = SIM_PLANE_X,
                       overrides: str | None = None):
    """The scenario of one stop test (App. B Method steps 1-5, 10-11).

    The robot runs along the full rail from start_position at ``speed``. With ``sensor="beam"``
    the socket command is masked (input_mask bit 0) and nobody is in the cell: only the beam on
    stop_1 can stop the robot. With ``sensor="ssm"`` a stationary intruder stands on the rail line
    at the static pause threshold S from the stand, so the SSM chain trips when the robot (its
    base circle) reaches the plane. The static mode keeps the trigger distance independent of the
    speed, as App. B requires (constant event positions). The resume dwell after start-up is
    shortened so that the robot starts sooner; it plays no part in the stop.
    """
    from pydrake.common.yaml import yaml_load_typed

    from ssm_diagram.scenario import Scenario, load_scenario
    from systems.oracle_tracker import OracleTracker
    from systems.ssm_controller import separation_distance

    scenario = load_scenario(base, overrides)
    interface = {"rail_min": SIM_RAIL[0], "rail_max": SIM_RAIL[1], "programmed_speed": speed,
                 "start_position": start_position}
    # Static K_R must cover the fastest run (the controller stops a robot faster than
    # its K_R), and one K_R for all runs keeps the trigger distance, and so the event
    # position, the same at every speed, as the appendix requires.
    ssm = {"mode": "static", "resume_dwell": 0.2, "resume_hysteresis": 0.02,
           "robot_speed": max(speed, SIM_V100)}
    data: dict[str, Any] = {"interface": interface, "ssm": ssm}
    if sensor == "beam":
        interface["input_mask"] = 1
        data["people"] = []
    elif sensor == "ssm":
        static = yaml_load_typed(schema=Scenario, data=json.dumps({"ssm": ssm}),
                                 defaults=scenario, retain_map_defaults=True).ssm
        trigger = float(separation_distance(static.human_speed, static.robot_speed, static))
        data["people"] = [{"id": 1, "kind": "mannequin", "start_time": 0.0,
                           "waypoints": [[plane + trigger, 0.0]], "speeds": [], "dwells": []}]
    else:
        raise ValueError(f"sensor must be 'beam' or 'ssm', got {sensor!r}")
    merged = yaml_load_typed(schema=Scenario, data=json.dumps(data), defaults=scenario,
                             retain_map_defaults=True)
    # The oracle tracker: App. B's intruder stands in the cell from t = 0, while a laser
    # tracker records its background, so it would become background (§3). The oracle's rate
    # and latency do not enter t_d for a stationary intruder (its position is right however
    # late it is reported).
    merged.tracker = OracleTracker()
    merged.name = f"stop_test_{sensor}_{speed:.3f}"
    merged.validate()
    return merged


def run_stop_test(speed: float, sensor: str, start_position: float, *,
                  plane: float = SIM_PLANE_X, overrides: str | None = None,
                  settle: float = 0.15, max_time: float = 8.0) -> StopRun:
    """Runs the robot past the sensor and records where it comes to rest (Method step 6)."""
    from pydrake.systems.primitives import LogVectorOutput

    from ssm_diagram.builder import make_ssm_diagram
    from systems.beam_break import BeamBreakConfig, add_beam_break
    from systems.ims import ROBOT_LOG, RobotLogConfig, RobotLogSystem
    from systems.robot_interface import STATUS, ArbitrationState

    scenario = stop_test_scenario(speed, start_position, sensor, plane=plane, overrides=overrides)

    def callback(builder, ports):
        log = builder.AddNamedSystem("robot_log", RobotLogSystem(
            RobotLogConfig(position_noise=0.0), ports["kinematics"]))
        builder.Connect(ports["robot_state"], log.GetInputPort("robot_state"))
        beam = None
        if sensor == "beam":
            beam = add_beam_break(builder, ports["robot_state"], ports["interface"],
                                  ports["kinematics"], BeamBreakConfig(offset=plane))
        state_log = LogVectorOutput(ports["robot_state"], builder, scenario.plant_time_step)
        return {"robot_log": log, "beam": beam, "interface": ports["interface"],
                "state_log": state_log}

    ssm = make_ssm_diagram(scenario, prebuild_callback=callback)
    simulator = ssm.create_simulator()
    context = simulator.get_mutable_context()
    interface = ssm.extra["interface"]
    log = ssm.extra["robot_log"]
    t = 0.0
    while True:
        t += 0.05
        simulator.AdvanceTo(t)
        status = interface.GetOutputPort("status").Eval(interface.GetMyContextFromRoot(context))
        stopped = (status[STATUS["arbitration_state"]] == ArbitrationState.STOPPED
                   and status[STATUS["rail_position"]] > plane)
        if stopped or t > max_time:
            break
    if not stopped:
        raise RuntimeError(f"stop test ({sensor}, {speed} m/s) did not stop within {max_time} s")
    simulator.AdvanceTo(t + settle)
    record = log.GetOutputPort("robot_log_record").Eval(log.GetMyContextFromRoot(context))
    # When the robot passed the event position in the plant: the TCP (the reflector) for the
    # beam, the base circle (the rail) for the SSM run, whose base circle is then exactly S from
    # the intruder.
    states = ssm.extra["state_log"].FindLog(context)
    t_log, x_log = states.sample_times(), states.data().T
    if sensor == "beam":
        nq = ssm.kinematics.num_positions
        along = np.array([ssm.kinematics.point_positions(x[:nq])[0, 0] for x in x_log])
    else:
        along = x_log[:, 0]
    k = int(np.flatnonzero(along > plane)[0])
    event = float(t_log[k - 1] + (plane - along[k - 1]) / (along[k] - along[k - 1])
                  * (t_log[k] - t_log[k - 1]))
    return StopRun(sensor=sensor, speed=float(speed), rep=-1, start_position=start_position,
                   stop_position=float(record[ROBOT_LOG["rail"]]),
                   stop_issue_time=float(status[STATUS["stop_issue_time"]]),
                   event_time=event, sim_seconds=float(context.get_time()))


def configured_timing(overrides: str | None = None, *, base: str = SIM_BASE_SCENARIO,
                      beam_response: float = 0.0003) -> dict[str, Any]:
    """What the simulation is configured to do, for comparison with the fits.

    t_r (beam-break chain): the beam's response, the interface's poll wait and its respond
    phase. The mean takes half a poll period (the event phase is random); the worst case is the
    interface's ``timing_budget`` (poll period + respond delay). a: the interface's
    stop_deceleration. t_d (SSM sensor chain minus the beam chain): for a stationary intruder only
    the robot-position path and the controller/command stages of ``ssm_diagram.timing`` count
    (the intruder's position does not change while it is late), with their delay-line sampling.
    Periodic stages contribute half their period on average and all of it in the worst case.
    """
    from ssm_diagram.timing import timing_stages
    from systems.robot_interface import timing_budget as interface_budget

    scenario = stop_test_scenario(1.0, 0.0, "ssm", base=base, overrides=overrides)
    iface = interface_budget(scenario.interface)
    p = scenario.interface
    detection = ("SSM controller period", "command link", "delay-line sampling (common path)")
    stages = [s for s in timing_stages(scenario) if s.path == "robot" or s.name in detection]
    t_d_mean = sum(s.seconds if s.kind == "latency" else 0.5 * s.seconds for s in stages)
    t_d_worst = sum(s.seconds for s in stages)
    return {
        "t_r_mean_s": p.respond_delay + 0.5 * p.poll_period + beam_response,
        "t_r_worst_s": iface["reaction_time"] + beam_response,
        "interface_timing_budget": iface,
        "a_mps2": p.stop_deceleration,
        "respond_delay_s": p.respond_delay,
        "t_d_mean_s": t_d_mean,
        "t_d_worst_s": t_d_worst,
        "t_d_stages": [dc.asdict(s) for s in stages],
        "acceleration_mps2": p.acceleration,
    }


def _approach_distance(speed: float, acceleration: float) -> float:
    # Reach full speed, then cruise a little before the sensor.
    return speed * speed / (2.0 * acceleration) + max(0.08, 0.1 * speed)


def run_sim_experiment(speeds_pct=SIM_SPEEDS_PCT, reps: int = 3, *, seed: int = 0,
                       sensors=("beam", "ssm"), confidence: float = 0.999, sided: str = "one",
                       overrides: str | None = None, progress: bool = True) -> dict[str, Any]:
    """App. B Method steps 1-13 in simulation; returns the runs, the fits and the checks.

    Each repetition starts a random distance (up to SIM_PHASE_WINDOW of travel) further back, so
    the event falls at a random phase of the periodic tasks and the regression has residual
    variance, as repeated real runs do.
    """
    from tqdm import tqdm

    configured = configured_timing(overrides)
    acceleration = configured["acceleration_mps2"]
    rng = np.random.default_rng(seed)
    jobs = [(sensor, pct, rep) for sensor in sensors for pct in speeds_pct for rep in range(reps)]
    runs: list[StopRun] = []
    # The interface warns, rightly, every time the socket is masked; here that is the point.
    interface_logger = logging.getLogger("systems.robot_interface")
    level = interface_logger.level
    interface_logger.setLevel(logging.ERROR)
    try:
        for sensor, pct, rep in tqdm(jobs, desc="App. B stop tests", unit="run",
                                     disable=not progress):
            v = pct / 100.0 * SIM_V100
            start = SIM_PLANE_X - _approach_distance(v, acceleration) - rng.uniform(
                0.0, SIM_PHASE_WINDOW) * v
            run = run_stop_test(v, sensor, start, overrides=overrides)
            runs.append(dc.replace(run, rep=rep))
    finally:
        interface_logger.setLevel(level)
    result: dict[str, Any] = {"configured": configured, "v100_mps": SIM_V100,
                              "speeds_pct": list(speeds_pct), "reps": reps, "seed": seed,
                              "runs": [dc.asdict(r) for r in runs]}
    beam = [r for r in runs if r.sensor == "beam"]
    if beam:
        fit = fit_robot_parameters([r.speed for r in beam], [r.stop_position for r in beam],
                                   SIM_V100, confidence=confidence, sided=sided)
        result["robot_fit"] = fit.as_dict()
        result["checks"] = {
            "t_r": _check(fit.reaction_time, fit.reaction_time_ci, configured["t_r_mean_s"]),
            "a": _check(fit.deceleration, fit.deceleration_ci, configured["a_mps2"]),
        }
        result["checks"]["t_r"]["worst_case_s"] = configured["t_r_worst_s"]
        result["checks"]["t_r"]["worst_case_below_upper_bound"] = bool(
            configured["t_r_worst_s"] <= fit.reaction_time_upper)
    ssm_runs = [r for r in runs if r.sensor == "ssm"]
    if beam and ssm_runs:
        mean_beam = {}
        for r in beam:
            mean_beam.setdefault(r.speed, []).append(r.stop_position)
        diffs = [(r.speed, r.stop_position - float(np.mean(mean_beam[r.speed])))
                 for r in ssm_runs if r.speed in mean_beam]
        det = fit_detection_time([d[0] for d in diffs], [d[1] for d in diffs],
                                 confidence=confidence, sided=sided)
        result["detection_fit"] = det.as_dict()
        # The simulation's own t_d: the mean event-to-pause delay of the SSM chain minus that
        # of the beam, read from the diagram's internals (the fit never sees these). The event
        # times come from a state logger at the plant step, which may be one step off against
        # what the interface's update reads; the difference cancels that.
        observed = float(np.mean([r.issue_delay for r in ssm_runs])
                         - np.mean([r.issue_delay for r in beam]))
        result["observed"] = {
            "beam_issue_delay_mean_s": float(np.mean([r.issue_delay for r in beam])),
            "ssm_issue_delay_mean_s": float(np.mean([r.issue_delay for r in ssm_runs])),
            "t_d_s": observed,
            "t_r_s": float(np.mean([r.issue_delay for r in beam])) + configured["respond_delay_s"]}
        chk = _check(det.detection_time, det.detection_time_ci, observed)
        chk.update({
            "model_mean_s": configured["t_d_mean_s"], "worst_case_s": configured["t_d_worst_s"],
            "within_model_range": bool(configured["t_d_mean_s"] - abs(det.detection_time_ci)
                                       <= det.detection_time <= configured["t_d_worst_s"])})
        result["checks"]["t_d"] = chk
    result["sim_seconds"] = float(sum(r.sim_seconds for r in runs))
    return _json_clean(result)


def _check(fitted: float, ci: float, configured: float) -> dict[str, Any]:
    return {"fitted": fitted, "ci": ci, "configured": configured,
            "error": fitted - configured, "within_ci": bool(abs(fitted - configured) <= abs(ci))}


def sim_markdown(result: dict[str, Any]) -> str:
    """A Markdown report of the simulated App. B experiment."""
    c = result["configured"]
    out = ["# Simulated NISTIR 7851 App. B stop tests", "",
           (f"Speeds {', '.join(f'{p:g}' for p in result['speeds_pct'])} % of V100 = "
           f"{result['v100_mps']} m/s, {result['reps']} repetitions each (random event phase), "
           f"seed {result['seed']}; {len(result['runs'])} runs, "
           f"{result['sim_seconds']:.1f} s simulated."), "",
           ("| parameter | fitted | one-sided CI | configured (mean) | configured (worst) | "
           "within CI |"), "|---|---|---|---|---|---|"]
    names = {"t_r": ("t_r (s)", "t_r_worst_s"), "a": ("a (m/s²)", None),
             "t_d": ("t_d (s)", "t_d_worst_s")}
    for key, chk in result.get("checks", {}).items():
        label, worst = names[key]
        out.append(f"| {label} | {chk['fitted']:.4f} | {chk['ci']:+.4f} | "
                   f"{chk['configured']:.4f} | {_fmt(c[worst]) if worst else '-'} | "
                   f"{'yes' if chk['within_ci'] else 'NO'} |")
    if "t_d" in result.get("checks", {}):
        chk = result["checks"]["t_d"]
        out += ["", (f"t_d: the 'configured (mean)' column is the simulation's own detection "
                     f"delay (mean event-to-pause delay of the SSM chain minus the beam's, read "
                     f"from the diagram, {chk['configured']:.4f} s). The timing model's "
                     f"half-period mean is {chk['model_mean_s']:.4f} s and its worst case "
                     f"{chk['worst_case_s']:.4f} s; the fit lies "
                     f"{'inside' if chk['within_model_range'] else 'OUTSIDE'} that range. It "
                     "sits above the half-period mean because the periodic tasks all start at "
                     "t = 0 and their periods are commensurate: when a consumer ticks at the "
                     "same instant as its producer it reads the producer's previous value "
                     "(the 20 ms controller always sees the 10 ms robot circles from one poll "
                     "earlier), so several stages wait a full period, not half of one.")]
    out += ["", ("Configured t_r = interface respond delay + poll wait + beam response "
            f"(0.3 ms); the interface's timing_budget gives the worst case "
            f"{c['interface_timing_budget']['reaction_time']:.4f} s without the beam. "
            "Configured t_d = the robot-position path and the controller and command stages of "
            "ssm_diagram.timing (half periods on average)."), "",
            "## Detection stages", "", "| stage | s | kind |", "|---|---|---|"]
    out += [f"| {s['name']} | {s['seconds']:.4f} | {s['kind']} |" for s in c["t_d_stages"]]
    out += ["", "## Runs", "", "| sensor | speed (m/s) | rep | start (m) | stop (m) |",
            "|---|---|---|---|---|"]
    out += [f"| {r['sensor']} | {r['speed']:.3f} | {r['rep']} | {r['start_position']:.4f} | "
            f"{r['stop_position']:.4f} |" for r in result["runs"]]
    return "\n".join(out) + "\n"


def plot_sim(result: dict[str, Any], path: str | Path) -> None:
    """Stop positions with the fitted quadratic (beam) and line (SSM minus beam)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = result["runs"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    beam = [r for r in runs if r["sensor"] == "beam"]
    if "robot_fit" in result:
        f = result["robot_fit"]
        i = np.linspace(0.0, 1.0, 200)
        ax1.plot([100 * r["speed"] / result["v100_mps"] for r in beam],
                 [1e3 * r["stop_position"] for r in beam], "ko", ms=4, label="beam-break stops")
        ax1.plot(100 * i, 1e3 * (f["intercept"] + f["direction"] * (f["c1"] * i + f["c2"] * i**2)),
                 "b-", label=f"fit: t_r={f['reaction_time']:.4f} s, "
                 f"a={f['deceleration']:.2f} m/s²")
    ax1.set_xlabel("speed (% of V100)")
    ax1.set_ylabel("rest position on the rail (mm)")
    ax1.set_title("Robot parameters (beam break)")
    ax1.grid(True, alpha=0.4)
    ax1.legend(fontsize=8)
    if "detection_fit" in result:
        d = result["detection_fit"]
        means: dict[float, list[float]] = {}
        for r in beam:
            means.setdefault(r["speed"], []).append(r["stop_position"])
        ssm = [r for r in runs if r["sensor"] == "ssm" and r["speed"] in means]
        v = np.array([r["speed"] for r in ssm])
        diff = np.array([r["stop_position"] - np.mean(means[r["speed"]]) for r in ssm])
        ax2.plot(1e3 * v, 1e3 * diff, "ks", ms=4, label="SSM stop - mean beam stop")
        vv = np.linspace(0.0, result["v100_mps"], 50)
        ax2.plot(1e3 * vv, 1e3 * (d["intercept"] + d["detection_time"] * vv), "b-",
                 label=f"fit: t_d={d['detection_time']:.4f} s "
                 f"(+{d['detection_time_ci']:.4f})")
    ax2.set_xlabel("speed (mm/s)")
    ax2.set_ylabel("difference of rest positions (mm)")
    ax2.set_title("Sensor detection time (SSM chain)")
    ax2.grid(True, alpha=0.4)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _run_sim(args: argparse.Namespace) -> dict[str, Any]:
    speeds = SIM_SPEEDS_PCT if not args.speeds else tuple(
        float(s) for s in args.speeds.split(","))
    result = run_sim_experiment(speeds, args.reps, seed=args.seed, confidence=args.confidence,
                                sided=args.sided, overrides=args.overrides)
    print(sim_markdown(result).split("## Detection stages")[0])
    out = Path(args.out or "results/reaction_time_sim")
    out.mkdir(parents=True, exist_ok=True)
    (out / "reaction_time_sim.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "reaction_time_sim.md").write_text(sim_markdown(result))
    plot_sim(result, out / "reaction_time_sim.png")
    print(f"wrote {out / 'reaction_time_sim.json'}, {out / 'reaction_time_sim.md'}, "
          f"{out / 'reaction_time_sim.png'}")
    return result


# Modes of the command line.
MODES = {"table1": _run_table1, "sim": _run_sim}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="ssm-reaction-time",
        description="NISTIR 7851 Appendix B: robot reaction time, deceleration, detection time.",
    )
    ap.add_argument(
        "--mode",
        choices=sorted(MODES),
        default="table1",
        help="table1 (default): reproduce Table 2 from the report's Table 1; sim: run the "
        "App. B stop tests in the simulated testbed and fit them",
    )
    ap.add_argument("--table1-csv", default=None, help="Table 1 CSV (default: the bundled copy)")
    ap.add_argument("--confidence", type=float, default=0.999)
    ap.add_argument("--sided", choices=["one", "two"], default="one")
    ap.add_argument(
        "--out", default=None, help="directory for table2.json, table2.md, reaction_time.png "
        "(sim: reaction_time_sim.*, default results/reaction_time_sim)"
    )
    ap.add_argument("--speeds", default=None,
                    help="sim: comma-separated speeds in %% of V100 (default: Table 1's)")
    ap.add_argument("--reps", type=int, default=3, help="sim: repetitions per speed")
    ap.add_argument("--seed", type=int, default=0, help="sim: event-phase seed")
    ap.add_argument("--set", dest="overrides", default=None,
                    help="sim: YAML overrides of the base scenario, e.g. "
                    "'{interface: {respond_delay: 0.2}}'")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    MODES[args.mode](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
