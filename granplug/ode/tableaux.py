"""Butcher tableaux of the native explicit Runge–Kutta methods (:mod:`granplug.ode.rk`), typed
from the published papers, and the composition weights of the symplectic methods.

Each :class:`Tableau` holds ``a`` (s, s), ``b`` (s,), ``btilde`` = b − b̂ (s,, the embedded
error estimate's weights), ``c`` (s,), the orders ``order`` (of b) and ``embedded`` (of b̂),
whether the last stage is evaluated at the step's end (``fsal``: a_s = b, so it is the next
step's first stage), and the continuous extension ``theta`` (s, d + 1): the interpolant over a
step from t to t + h is ``y(t + θh) = y(t) + h Σ_i b_i(θ) k_i`` with
``b_i(θ) = Σ_p theta[i, p] θ^p``.

- Tsit5: Ch. Tsitouras, "Runge–Kutta pairs of order 5(4) satisfying only the first column
  simplifying assumption", Computers & Mathematics with Applications 62 (2011) 770–775,
  Table 1 (the pair) and its free fourth-order continuous extension, in the 16-digit values
  that paper's coefficients give.
- BS3: P. Bogacki, L. F. Shampine, "A 3(2) pair of Runge–Kutta formulas", Applied
  Mathematics Letters 2 (1989) 321–325; FSAL, with the cubic Hermite interpolant on the
  step's two ends (its slopes are stages 1 and 4).
- Vern6: J. H. Verner's "efficient" 6(5) pair of 9 stages (FSAL, the 9th stage at the step's
  end), from his published table of coefficients (RKV65.IIIXb.Efficient), with its
  fifth-order continuous extension: one more stage, computed only for a step that is
  interpolated (a sample, an event or dense output inside it).

``a``, ``b``, ``btilde``, ``c`` and ``theta`` cover every stage, those of the interpolant
too (whose weights in b and btilde are 0); ``stages`` is the number a step computes.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np


@dataclass(frozen=True)
class Tableau:
    name: str
    a: np.ndarray
    b: np.ndarray
    btilde: np.ndarray
    c: np.ndarray
    order: int
    embedded: int
    fsal: bool
    theta: np.ndarray  # (s, d + 1): b_i(θ) = Σ_p theta[i, p] θ^p
    # the stages of a step (the rest, if any, are computed only for its interpolant)
    stages_main: int = 0

    @property
    def stages(self) -> int:
        return self.stages_main or len(self.b)

    @property
    def degree(self) -> int:
        return self.theta.shape[1] - 1

    def interpolant_at_end(self) -> np.ndarray:
        """(s, d + 1): the same polynomials in s = θ − 1 ∈ [−1, 0] (coefficients of s^j),
        the form :class:`granplug.ode.dense.NordsieckHistory` keeps."""
        d = self.degree
        out = np.zeros_like(self.theta)
        for p in range(d + 1):
            for j in range(p + 1):
                out[:, j] += self.theta[:, p] * comb(p, j)
        return out


def _hermite(b: np.ndarray) -> np.ndarray:
    """The cubic Hermite interpolant of an FSAL method (slopes: the first and last stages) as
    b_i(θ): (3θ² − 2θ³) b_i + [i = 1](θ − 2θ² + θ³) + [i = s](θ³ − θ²)."""
    s = len(b)
    th = np.zeros((s, 4))
    th[:, 2] = 3.0 * b
    th[:, 3] = -2.0 * b
    th[0, 1] += 1.0
    th[0, 2] += -2.0
    th[0, 3] += 1.0
    th[s - 1, 2] += -1.0
    th[s - 1, 3] += 1.0
    return th


def _tsit5() -> Tableau:
    c = np.array([0.0, 0.161, 0.327, 0.9, 0.9800255409045097, 1.0, 1.0])
    a = np.zeros((7, 7))
    a[1, 0] = 0.161
    a[2, :2] = [-0.008480655492356989, 0.335480655492357]
    a[3, :3] = [2.897153057105493, -6.359448489975075, 4.3622954328695815]
    a[4, :4] = [5.325864828439257, -11.748883564062828, 7.4955393428898365, -0.09249506636175525]
    a[5, :5] = [
        5.86145544294642,
        -12.92096931784711,
        8.159367898576159,
        -0.071584973281401,
        -0.028269050394068383,
    ]
    a[6, :6] = [
        0.09646076681806523,
        0.01,
        0.4798896504144996,
        1.379008574103742,
        -3.290069515436081,
        2.324710524099774,
    ]
    b = a[6].copy()
    btilde = np.array(
        [
            -0.00178001105222577714,
            -0.0008164344596567469,
            0.007880878010261995,
            -0.1447110071732629,
            0.5823571654525552,
            -0.45808210592918697,
            1.0 / 66.0,
        ]
    )
    # the free continuous extension: b_i(θ) = r_i1 θ + r_i2 θ² + r_i3 θ³ + r_i4 θ⁴
    theta = np.zeros((7, 5))
    theta[0, 1:] = [1.0, -2.763706197274826, 2.9132554618219126, -1.0530884977290216]
    theta[1, 2:] = [0.13169999999999998, -0.2234, 0.1017]
    theta[2, 2:] = [3.9302962368947516, -5.941033872131505, 2.490627285651253]
    theta[3, 2:] = [-12.411077166933676, 30.33818863028232, -16.548102889244902]
    theta[4, 2:] = [37.50931341651104, -88.1789048947664, 47.37952196281928]
    theta[5, 2:] = [-27.896526289197286, 65.09189467479366, -34.87065786149661]
    theta[6, 2:] = [1.5, -4.0, 2.5]
    return Tableau("tsit5", a, b, btilde, c, 5, 4, True, theta)


def _bs3() -> Tableau:
    c = np.array([0.0, 0.5, 0.75, 1.0])
    a = np.zeros((4, 4))
    a[1, 0] = 0.5
    a[2, 1] = 0.75
    a[3, :3] = [2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0]
    b = a[3].copy()
    bhat = np.array([7.0 / 24.0, 0.25, 1.0 / 3.0, 0.125])
    return Tableau("bs3", a, b, b - bhat, c, 3, 2, True, _hermite(b))


def _vern6() -> Tableau:
    """Verner's "efficient" 6(5) pair (J. H. Verner, "Explicit Runge–Kutta pairs with lower
    stage-order", Numerical Algorithms 65 (2014) 555–577; the coefficients of his table
    RKV65.IIIXb.Efficient), 9 stages, the 9th at the step's end (FSAL), and the continuous
    extension of order 5 that one more stage (c = 1/2, computed only for a step that is
    interpolated) gives."""
    c = np.array([0.0, 0.06, 0.09593333333333333, 0.1439, 0.4973, 0.9725, 0.9995, 1.0, 1.0, 0.5])
    a = np.zeros((10, 10))
    a[1, 0] = 0.06
    a[2, :2] = [0.019239962962962962, 0.07669337037037037]
    a[3, :3] = [0.035975, 0.0, 0.107925]
    a[4, :4] = [1.3186834152331484, 0.0, -5.042058063628562, 4.220674648395414]
    a[5, :5] = [
        -41.872591664327516,
        0.0,
        159.4325621631375,
        -122.11921356501003,
        5.531743066200054,
    ]
    a[6, :6] = [
        -54.430156935316504,
        0.0,
        207.06725136501848,
        -158.61081378459,
        6.991816585950242,
        -0.018597231062203234,
    ]
    a[7, :7] = [
        -54.66374178728198,
        0.0,
        207.95280625538938,
        -159.2889574744995,
        7.018743740796944,
        -0.018338785905045722,
        -0.0005119484997882099,
    ]
    a[8, :8] = [
        0.03438957868357036,
        0.0,
        0.0,
        0.2582624555633503,
        0.42093711896735373,
        4.40539646966931,
        -176.48311902429865,
        172.36413340141507,
    ]
    # the interpolation stage
    a[9, :9] = [
        0.016524159013572806,
        0.0,
        0.0,
        0.3053128187514179,
        0.2071200938201979,
        -1.2938791406551232,
        57.11988411588149,
        -55.87979207510932,
        0.024830028297766014,
    ]
    b = np.zeros(10)
    b[:9] = a[8, :9]
    btilde = np.zeros(10)  # b − b̂: Verner's b̂ − b with the sign turned
    btilde[:9] = [
        -0.014710097800254537,
        0.0,
        0.0,
        0.033151232611697925,
        -0.04853110633560249,
        3.5988172446704234,
        -176.48311902429865,
        172.97125289059287,
        -0.056861139440475692,
    ]
    theta = np.zeros((10, 7))
    theta[0, 1:] = [
        1.0,
        -5.308169607103576,
        10.18168044895868,
        -7.520036991611715,
        0.9340485368631161,
        0.7468671915770651,
    ]
    theta[3, 2:] = [
        6.272050253212501,
        -16.02618147467746,
        12.844356324519617,
        -1.148794504476759,
        -1.6831681430145497,
    ]
    theta[4, 2:] = [
        6.876491702846305,
        -24.635767260846333,
        33.21078648379717,
        -17.494615282636438,
        2.4640414758066497,
    ]
    theta[5, 2:] = [
        -35.5444517105996,
        165.7016170190242,
        -385.4635395491143,
        442.43241370157017,
        -182.7206429912112,
    ]
    theta[6, 2:] = [
        1918.6548566980114,
        -9268.121508966042,
        20858.33702877255,
        -22645.82767158481,
        8960.474176055993,
    ]
    theta[7, 2:] = [
        -1883.0698021327183,
        9101.025187200634,
        -20473.188551959536,
        22209.765551256534,
        -8782.168250963499,
    ]
    theta[8, 2:] = [
        0.11902479635123644,
        -0.12502696705039375,
        1.779956919394999,
        -4.660932123043763,
        2.886977374347921,
    ]
    theta[9, 2:] = [-8.0, 32.0, -40.0, 16.0, 0.0]
    return Tableau("vern6", a, b, btilde, c, 6, 5, True, theta, stages_main=9)


TABLEAUX = {"tsit5": _tsit5, "bs3": _bs3, "vern6": _vern6}


def tableau(name: str) -> Tableau:
    return TABLEAUX[name]()


# --- symplectic compositions of velocity Verlet (kick–drift–kick) ------------------------------
_CBRT2 = 2.0 ** (1.0 / 3.0)
# Forest & Ruth (1990) / Yoshida (1990): three Verlet steps of w1, w0, w1 times the step
YOSHIDA4 = np.array([1.0 / (2.0 - _CBRT2), -_CBRT2 / (2.0 - _CBRT2), 1.0 / (2.0 - _CBRT2)])
VERLET = np.array([1.0])
