"""What a first run compiles: one specialisation per kernel, and no row step only for a few copies.

numba compiles a kernel once per argument layout. ``Assembled.kernel`` hands
the kernels C-contiguous arrays whatever the wake, so the uniform-wake
system (both-contiguous arrays, typed C) and the distributed one (whose
``L`` is a transpose) share every compiled kernel; ``BatchState.use_tiles``
steps a few copies in tiles, bit for bit their row step. The time these save
is measured by ``benchmarks/bench_first_run.py``, not here.
"""

from __future__ import annotations

import numba
import numpy as np

from vivenv import SystemParams
from vivenv.envs import config as C
from vivenv.envs.batch import BatchState
from vivenv.physics.model import assemble


def test_the_kernels_see_one_layout_whatever_the_wake() -> None:
    systems = [assemble(SystemParams(wake=w, n_modes=n)) for w in ("distributed", "uniform")
               for n in (4, 10)]  # fmt: skip
    types = {tuple(numba.typeof(a) for a in asm.kernel[:6]) for asm in systems}
    assert len(types) == 1
    assert all(a.flags.c_contiguous for asm in systems for a in asm.kernel[:6])
    # the model's own arrays are left as they were (numpy code reads them)
    assert np.array_equal(systems[0].kernel.L, systems[0].L) and systems[0].L.flags.f_contiguous


def test_a_few_copies_in_tiles_step_as_their_rows() -> None:
    cfg = C.make_config(warmup=0.5)
    speeds = np.array([0.8, 1.0, 1.3])
    rows, tiles = BatchState(cfg, 3, speeds), BatchState(cfg, 3, speeds)
    assert not rows.soa  # three copies step row by row by default
    tiles.use_tiles()
    for st in (rows, tiles):
        for i in range(3):
            st.reset_row(i, np.random.default_rng(i), None)
    for a in np.random.default_rng(5).uniform(-1, 1, (20, 3)):
        for st in (rows, tiles):
            st.buf.act[:] = a
            st.step()
    for name in ("X", "obs", "rew", "aux", "status"):
        a, b = getattr(rows.buf, name), getattr(tiles.buf, name)
        assert a.tobytes() == b.tobytes(), name
