"""The Sec. 6 feature vector of a configuration matrix C2: a pre-filter, never the final word.

The paper's Sec. 6 compares feature vectors (vertex and edge counts, determinant, spectrum) of
configuration matrices: two matrices with different vectors are not isomorphic, two with the
same vector may still differ. Here the vector is computed so that it is exactly invariant under
relabelling: the characteristic polynomial det(xI - C2) in exact integers (Faddeev-LeVerrier),
the determinant read off it, and the spectrum from its square-free factors (Yun's algorithm over
the rationals), so repeated roots come out equal to rounding whatever the module order.

Identification does not rest on it: `identification.identify` looks up canonical keys
(canonical.py). The collision search in the tests shows why: every Conro tree of N modules has
the same vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from conro_mj.robot.configuration import Configuration
from conro_mj.topology.graphs import configuration_matrix

__all__ = ["FeatureVector", "characteristic_polynomial", "feature_vector"]


@dataclass(frozen=True)
class FeatureVector:
    """Sec. 6's features of a configuration matrix C2: a pre-filter, never the final word.

    Equal for isomorphic configurations (the characteristic polynomial is computed exactly in
    integers and the spectrum is derived from it, so permuting C2 cannot change a rounding);
    unequal vectors prove non-isomorphism, equal ones prove nothing.
    """

    vertices: int
    edges: int
    determinant: int
    spectrum: tuple[tuple[float, float], ...]
    charpoly: tuple[int, ...]


def characteristic_polynomial(a: np.ndarray) -> tuple[int, ...]:
    """Exact integer coefficients of det(xI - A), highest degree first (Faddeev-LeVerrier).

    Runs in int64 while the intermediate values are provably small enough, else in Python ints.
    """
    a = np.asarray(a)
    n = a.shape[0]
    ai = a.astype(np.int64)
    row_bound = int(np.abs(ai).sum(axis=1).max()) if n else 0
    coeffs = [1]
    m = np.zeros((n, n), dtype=np.int64)
    ident = np.eye(n, dtype=np.int64)
    use_obj = False
    for k in range(1, n + 1):
        if not use_obj and (int(np.abs(m).max(initial=0)) + abs(coeffs[-1])) * max(
                row_bound, 1) ** 2 * n > 2 ** 62:
            use_obj = True
            ai = ai.astype(object)
            m = m.astype(object)
            ident = ident.astype(object)
        m = ai @ m + coeffs[-1] * ident
        tr = int(np.trace(ai @ m))
        if tr % k:
            raise ArithmeticError("Faddeev-LeVerrier: trace not divisible (overflow?)")
        coeffs.append(-tr // k)
    return tuple(int(c) for c in coeffs)


def _poly_divmod(num: list[Fraction], den: list[Fraction]) -> tuple[list, list]:
    """Quotient and remainder of polynomials (coefficient lists, highest degree first)."""
    num = list(num)
    q = []
    while len(num) >= len(den):
        f = num[0] / den[0]
        q.append(f)
        for i, d in enumerate(den):
            num[i] -= f * d
        num.pop(0)
    while num and num[0] == 0:
        num.pop(0)
    return q, num


def _poly_gcd(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    """Monic greatest common divisor (Euclid over the rationals)."""
    while b:
        a, b = b, _poly_divmod(a, b)[1]
    return [c / a[0] for c in a]


def _derivative(a: list[Fraction]) -> list[Fraction]:
    n = len(a) - 1
    return [c * (n - i) for i, c in enumerate(a[:-1])]


def _squarefree(poly: tuple[int, ...]) -> list[tuple[list[Fraction], int]]:
    """Yun's square-free factorisation: [(monic factor, multiplicity), ...], degree >= 1."""
    f = [Fraction(c) for c in poly]
    a = _poly_gcd(f, _derivative(f))
    b = _poly_divmod(f, a)[0]
    c = _poly_divmod(_derivative(f), a)[0]
    d = _poly_sub(c, _derivative(b))
    factors, i = [], 1
    while len(b) > 1:
        a = _poly_gcd(b, d) if d else [x / b[0] for x in b]
        if len(a) > 1:
            factors.append((a, i))
        b = _poly_divmod(b, a)[0]
        c = _poly_divmod(d, a)[0] if d else []
        d = _poly_sub(c, _derivative(b))
        i += 1
    return factors


def _poly_sub(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    n = max(len(a), len(b))
    a = [Fraction(0)] * (n - len(a)) + list(a)
    b = [Fraction(0)] * (n - len(b)) + list(b)
    out = [x - y for x, y in zip(a, b, strict=True)]
    while out and out[0] == 0:
        out.pop(0)
    return out


_EXACT_SPECTRUM_MAX_DEGREE = 160


def _spectrum(poly: tuple[int, ...]) -> list[complex]:
    """Roots of an integer polynomial with multiplicity; square-free factors first (so repeated
    roots come out exact to rounding), plain numpy roots above a degree where that is slow."""
    core = _strip_trailing(poly)
    roots: list[complex] = [0j] * (len(poly) - len(core))
    if len(core) <= 1:
        return roots
    if len(core) > _EXACT_SPECTRUM_MAX_DEGREE:
        return roots + [complex(z) for z in np.roots(np.array(core, dtype=float))]
    for factor, mult in _squarefree(core):
        if len(factor) > 1:
            zs = np.roots(np.array([float(c) for c in factor]))
            roots += [complex(z) for z in zs] * mult
    return roots


def _strip_trailing(poly: tuple[int, ...]) -> tuple[int, ...]:
    """The polynomial divided by the largest power of x that divides it."""
    end = len(poly)
    while end > 1 and poly[end - 1] == 0:
        end -= 1
    return tuple(poly[:end])


def feature_vector(
    config_or_matrix: Configuration | np.ndarray, decimals: int = 6
) -> FeatureVector:
    """The feature vector of C2: vertex and edge counts, determinant, rounded sorted spectrum."""
    if isinstance(config_or_matrix, Configuration):
        c = configuration_matrix(config_or_matrix)
    else:
        c = np.asarray(config_or_matrix)
        if c.ndim != 2 or c.shape[0] != c.shape[1]:
            raise ValueError(f"configuration matrix must be square, got shape {c.shape}")
    n = c.shape[0]
    poly = characteristic_polynomial(c)
    determinant = (-1) ** n * poly[-1]
    spectrum = sorted((round(float(z.real), decimals) + 0.0, round(float(z.imag), decimals) + 0.0)
                      for z in _spectrum(poly))
    return FeatureVector(n, int(np.count_nonzero(c)), int(determinant), tuple(spectrum), poly)
