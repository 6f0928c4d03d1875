"""The cost model of the compiled step: floating-point operations counted from the loops.

``kernels.explicit_rhs`` / ``etd_step`` and their structure-of-arrays twins in
``kernels_soa`` do the same arithmetic, so one count serves both
(``benchmarks/bench_env.py`` turns it into GFLOP/s). Pure Python, no numba:
a change to the kernels' loops must be mirrored here (``tests/test_soa.py``
pins the default counts). ``kernels_soa`` re-exports these functions.
"""

from __future__ import annotations


def flops_per_rhs(n_modes: int, n_wake: int, n_quad: int, nonlinearity: str, tmd: bool) -> int:
    """Floating-point operations of one ``explicit_rhs`` (each add, multiply, divide).

    Counted from its loops (N modes, Nw wake variables, M quadrature nodes):
    absorber kinematics ``4N``; absorber force ``8`` (with a damper); fluid
    and lift scalars ``3``; modal forces ``N (2 Nw + 5)`` (``2 N Nw`` of them
    the lift projection ``L q``); local axial force ``M (6N + 6)`` (slopes
    ``4N``, force ``6``, projection ``2N`` per node), stretching ``9N + 3``;
    the modal update ``11N``; the wake ``2 + Nw (2N + 9)`` (``2 N Nw`` of
    them ``P y'``). Negations and comparisons are not counted.
    """
    N, Nw, M = n_modes, n_wake, n_quad
    f = 4 * N + (8 if tmd else 0) + 3 + N * (2 * Nw + 5) + 11 * N + 2 + Nw * (2 * N + 9)
    if nonlinearity == "local":
        f += M * (6 * N + 6)
    elif nonlinearity == "stretching":
        f += 9 * N + 3
    return f


def flops_per_etd_step(n_modes: int, n_wake: int, n_quad: int, nonlinearity: str,
                       tmd: bool) -> int:  # fmt: skip
    """Operations of one ``etd_step`` and the bookkeeping of its sub-step in ``advance``.

    Four right-hand sides; ten ``apply_fn`` passes (four that set, ``9N``
    per block pass plus one per other state; six that add, ``11N`` plus two);
    three element-wise passes (``4 n_state``); the axial measure of the block
    cache ``3N`` (if nonlinear) and the statistics ``6N + 10``.
    """
    N = n_modes
    ns = 2 * N + 2 + 2 * n_wake
    rest = ns - 2 * N
    fn = 4 * (9 * N + rest) + 6 * (11 * N + 2 * rest)
    bookkeeping = (3 * N if nonlinearity != "none" else 0) + 6 * N + 10
    return 4 * flops_per_rhs(N, n_wake, n_quad, nonlinearity, tmd) + fn + 4 * ns + bookkeeping


def flops_per_env_step(n_sub: int, n_modes: int, n_wake: int, n_quad: int, nonlinearity: str,
                       tmd: bool) -> int:  # fmt: skip
    """Operations of one env step: ``n_sub`` ETD steps and the measurement.

    The measurement is one full right-hand side (``explicit_rhs``), the five
    sensor sums ``10N`` and the observation and reward (about 10 more).
    """
    step = flops_per_etd_step(n_modes, n_wake, n_quad, nonlinearity, tmd)
    rhs = flops_per_rhs(n_modes, n_wake, n_quad, nonlinearity, tmd)
    return n_sub * step + rhs + 10 * n_modes + 10
