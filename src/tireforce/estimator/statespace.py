"""Small linear-systems tools for the ``kalman`` method, standard library only, run once at
start-up: the matrix exponential (zero-order-hold discretisation) and the steady-state
Kalman gain of a time-invariant model. Matrices are lists of rows of floats.

The ``kalman`` method's filters are time-invariant: each one's model and noise levels are
fixed by the tuning and the sample time, so its Kalman gain converges to a constant (the
solution of the discrete algebraic Riccati equation), computed here once; the step then
costs a few multiplications per state (an alpha-beta(-gamma) filter with optimal gains).
"""

from __future__ import annotations

import math

Matrix = list[list[float]]


def identity(n: int) -> Matrix:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def matmul(a: Matrix, b: Matrix) -> Matrix:
    """a b."""
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]


def transpose(a: Matrix) -> Matrix:
    return [list(row) for row in zip(*a, strict=True)]


def add(a: Matrix, b: Matrix) -> Matrix:
    return [[x + y for x, y in zip(ra, rb, strict=True)] for ra, rb in zip(a, b, strict=True)]


def scale(a: Matrix, s: float) -> Matrix:
    return [[x * s for x in row] for row in a]


def inverse(a: Matrix) -> Matrix:
    """Gauss-Jordan with partial pivoting (the matrices here are 1x1 to 3x3 and positive
    definite)."""
    n = len(a)
    m = [list(row) + identity(n)[i] for i, row in enumerate(a)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[pivot][col] == 0.0:
            raise ValueError("singular matrix")
        m[col], m[pivot] = m[pivot], m[col]
        p = m[col][col]
        m[col] = [x / p for x in m[col]]
        for r in range(n):
            if r != col:
                f = m[r][col]
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    return [row[n:] for row in m]


def expm(a: Matrix) -> Matrix:
    """exp(a) by scaling and squaring of the Taylor series (Moler and Van Loan's method 3):
    a is scaled by 2^-s to a norm below 0.25, where 16 terms are exact to rounding."""
    n = len(a)
    norm = max(sum(abs(x) for x in row) for row in a)
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    a_s = scale(a, 2.0 ** -s)
    result = identity(n)
    term = identity(n)
    for k in range(1, 17):
        term = scale(matmul(term, a_s), 1.0 / k)  # a^k / k!
        result = add(result, term)
    for _ in range(s):
        result = matmul(result, result)  # exp(a) = exp(a / 2^s)^(2^s)
    return result


def zoh(a: Matrix, b: list[float], dt_s: float) -> tuple[Matrix, list[float]]:
    """The exact discretisation of x' = a x + b u with u held over a step of dt_s:
    x_{k+1} = phi x_k + gamma u_k with phi = exp(a dt), gamma = int_0^dt exp(a s) ds b,
    both from the exponential of the augmented matrix [[a, b], [0, 0]] dt (Van Loan 1978)."""
    n = len(a)
    aug = [[a[i][j] * dt_s for j in range(n)] + [b[i] * dt_s] for i in range(n)]
    aug.append([0.0] * (n + 1))
    e = expm(aug)
    return [row[:n] for row in e[:n]], [e[i][n] for i in range(n)]


def integrated_noise(n: int, dt_s: float, psd: float) -> Matrix:
    """Process noise of a chain of n integrators driven at its last state by white noise of
    power spectral density ``psd``, over one step: Q_ij = psd dt^(2n - 1 - i - j) /
    ((n - 1 - i)! (n - 1 - j)! (2n - 1 - i - j)) (state i is the (n - 1 - i)-th integral of the
    noisy one; the continuous white-noise model, Bar-Shalom et al., Estimation with
    Applications to Tracking and Navigation, ch. 6.2)."""
    q = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            pi = n - 1 - i
            pj = n - 1 - j
            q[i][j] = psd * dt_s ** (pi + pj + 1) / (
                math.factorial(pi) * math.factorial(pj) * (pi + pj + 1))
    return q


_GAINS: dict[tuple[object, ...], tuple[Matrix, Matrix]] = {}
GAINS_CACHED = 256
"""Solutions kept per process: an estimator needs 8, the same for every estimator of one
tuning and sample time, so the many estimators of a batch, of several logs or of a
validation solve them once (a few tenths of a second each time otherwise)."""


def _key(m: Matrix) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(row) for row in m)


def steady_state_gain(f: Matrix, h: Matrix, q: Matrix, r: Matrix,
                      max_iterations: int = 200_000) -> tuple[Matrix, Matrix]:
    """(K, P) of the time-invariant Kalman filter x_{k+1} = f x_k + w (cov q), z = h x + v
    (cov r) at convergence: P the a-posteriori covariance, K the gain of the update
    x <- x + K (z - h x) after the prediction x <- f x. Iterates the Riccati recursion
    P- = f P f' + q, K = P- h' (h P- h' + r)^-1, P = (I - K h) P- from a large prior until P
    changes by less than 1e-12 of itself. Solved once per process for the same inputs
    (:data:`GAINS_CACHED`): the same floats, as new lists each call.

    :raises ValueError: no convergence (an unobservable or unstable model)."""
    key = (_key(f), _key(h), _key(q), _key(r), max_iterations)
    found = _GAINS.get(key)  # one lookup: safe with estimators made in several threads
    if found is None:
        found = _solve_gain(f, h, q, r, max_iterations)
        if len(_GAINS) >= GAINS_CACHED:
            _GAINS.clear()
        _GAINS[key] = found
    k, p = found
    return [list(row) for row in k], [list(row) for row in p]


def _solve_gain(f: Matrix, h: Matrix, q: Matrix, r: Matrix,
                max_iterations: int) -> tuple[Matrix, Matrix]:
    n = len(f)
    p = scale(identity(n), 1e6)
    ft = transpose(f)
    ht = transpose(h)
    eye = identity(n)
    for _ in range(max_iterations):
        p_pred = add(matmul(matmul(f, p), ft), q)  # P- = F P F' + Q
        s = add(matmul(matmul(h, p_pred), ht), r)  # S = H P- H' + R
        k = matmul(matmul(p_pred, ht), inverse(s))  # K = P- H' S^-1
        ikh = add(eye, scale(matmul(k, h), -1.0))
        p_new = matmul(ikh, p_pred)  # P = (I - K H) P-
        p_new = scale(add(p_new, transpose(p_new)), 0.5)  # symmetric against rounding
        change = max(abs(x - y) for rn, ro in zip(p_new, p, strict=True)
                     for x, y in zip(rn, ro, strict=True))
        size = max(abs(x) for row in p_new for x in row)
        p = p_new
        if change <= 1e-12 * size:
            return k, p
    raise ValueError("the Riccati recursion did not converge")
