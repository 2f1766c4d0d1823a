"""The C++ FILLOFFSETS reference (reference_cpu/, wrapped by harness.reference) against the numpy
oracle, against an independent brute force, and on its own invariants (docs/ARCHITECTURE.md,
section 2). Needs the extension: `make bootstrap` builds it."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.grids.compressed import fill_offsets, row_masks, row_order
from harness.grids.cpu_reference import STRATEGIES, FillOffsetsResult, cpu_fill_offsets, popcount_cells


def pack(bits: np.ndarray) -> np.ndarray:
    bits = np.asarray(bits, np.uint8).ravel()
    padded = np.zeros(((len(bits) + 31) // 32) * 32, np.uint8)
    padded[: len(bits)] = bits
    return np.packbits(padded, bitorder="little").view(np.uint32).copy()


def _uniform(p):
    return lambda rng, res: rng.random(res[0] * res[1] * res[2]) < p


def _runs(run_len, gap):
    """Rows made of runs of non-empty cells at random positions (surface-like clusters)."""

    def make(rng, res):
        mx, rows = res[0], res[1] * res[2]
        m = np.zeros((rows, mx), bool)
        for r in range(rows):
            x = int(rng.integers(0, max(1, gap)))
            while x < mx:
                m[r, x : x + int(rng.integers(1, run_len + 1))] = True
                x += run_len + int(rng.integers(1, gap + 1))
        return m.ravel()

    return make


def _single_cell_rows(rng, res):
    mx, rows = res[0], res[1] * res[2]
    m = np.zeros((rows, mx), bool)
    m[np.arange(rows), rng.integers(0, mx, rows)] = rng.random(rows) < 0.8
    return m.ravel()


def _per_row_density(rng, res):
    mx, rows = res[0], res[1] * res[2]
    return (rng.random((rows, mx)) < rng.choice([0.0, 0.02, 0.1, 0.5, 1.0], rows)[:, None]).ravel()


def _sphere_shell(rng, res):
    z, y, x = np.meshgrid(*(np.arange(n) + 0.5 for n in res[::-1]), indexing="ij")
    c = np.array(res) / 2 + rng.uniform(-1, 1, 3)
    d = np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)
    return (np.abs(d - 0.4 * min(res)) < 0.9).ravel()


def _diagonal(rng, res):
    mx, my, mz = res
    c = np.arange(mx * my * mz)
    return (c % mx) == ((c // mx) % my) % mx


def _alternating(rng, res):
    return (np.arange(res[0] * res[1] * res[2]) % 2) == 0


# (name, (Mx, My, Mz), generator): every case is seeded by its position in the list.
CASES = [
    ("empty", (7, 5, 3), _uniform(0.0)),
    ("full", (37, 4, 3), _uniform(1.1)),
    ("full_mx64", (64, 3, 3), _uniform(1.1)),
    ("one_cell_grid", (1, 1, 1), _uniform(1.1)),
    ("mx1_half", (1, 50, 40), _uniform(0.5)),
    ("mx1_sparse", (1, 200, 10), _uniform(0.05)),
    ("mx1000_few_rows", (1000, 2, 2), _uniform(0.01)),
    ("mx1000_clustered", (1000, 3, 1), _runs(4, 60)),
    ("mx5000_two_rows", (5000, 2, 1), _uniform(0.002)),
    ("single_cell_rows", (50, 20, 10), _single_cell_rows),
    ("mx31", (31, 9, 7), _uniform(0.2)),
    ("mx33", (33, 8, 8), _uniform(0.3)),
    ("mx63_sparse", (63, 6, 6), _uniform(0.1)),
    ("mx65", (65, 7, 5), _uniform(0.15)),
    ("mx100_runs", (100, 10, 10), _runs(5, 30)),
    ("mx127_sparse", (127, 12, 12), _uniform(0.02)),
    ("mx130_runs_long", (130, 6, 6), _runs(70, 20)),
    ("mx128_sparse", (128, 10, 10), _uniform(0.05)),
    ("sphere_shell", (24, 24, 24), _sphere_shell),
    ("dense", (45, 6, 6), _uniform(0.7)),
    ("diagonal", (29, 29, 2), _diagonal),
    ("alternating", (64 * 3 + 5, 4, 4), _alternating),
    ("per_row_density", (80, 15, 15), _per_row_density),
    ("mx2_clustered", (2, 60, 30), _uniform(0.4)),
]


def make_case(i: int):
    name, res, gen = CASES[i]
    rng = np.random.default_rng([2024, i])
    return name, res, pack(gen(rng, res))


@pytest.fixture(scope="module")
def cases():
    return [make_case(i) for i in range(len(CASES))]


def brute_force(D, res, perm):
    """Independent first fit: every candidate offset 0..NH tested at once (no cursors)."""
    masks = row_masks(D, res)
    mx = res[0]
    occ = np.zeros(int(masks.sum()) + mx + 1, bool)
    O = np.zeros(len(masks), np.uint32)
    nh = 0
    for r in perm:
        xs = np.flatnonzero(masks[r])
        if len(xs) == 0:
            continue
        if len(occ) < nh + mx + 1:
            occ = np.concatenate([occ, np.zeros(nh + mx + 1, bool)])
        bad = occ[np.arange(nh + 1)[:, None] + xs[None, :]].any(axis=1)
        o = int(np.argmin(bad))  # offset nh always fits, so some candidate is False
        occ[o + xs] = True
        O[r] = o
        nh = max(nh, o + int(xs[-1]) + 1)
    return O, nh


def check_valid(D, res, result: FillOffsetsResult):
    masks = row_masks(D, res)
    rows, xs = np.nonzero(masks)
    assert result.O.dtype == np.uint32 and result.O.shape == (len(masks),)
    assert np.all(result.O[~masks.any(axis=1)] == 0), "empty rows must get O = 0"
    slots = result.O[rows].astype(np.int64) + xs
    assert len(np.unique(slots)) == len(slots), "two non-empty cells share a slot"
    if len(slots):
        assert result.nh == int(slots.max()) + 1
        assert slots.max() < result.nh
    else:
        assert result.nh == 0
    assert result.nh <= result.capacity
    assert result.seconds >= 0.0


def test_enough_cases():
    assert len(CASES) >= 20
    names = [c[0] for c in CASES]
    assert len(set(names)) == len(names)


@pytest.mark.parametrize("i", range(len(CASES)), ids=[c[0] for c in CASES])
@pytest.mark.parametrize("order", ["increasing", "decreasing"])
def test_matches_numpy_oracle(cases, i, order):
    name, res, D = cases[i]
    O_ref, nh_ref = fill_offsets(D, res, order)
    perm = row_order(row_masks(D, res), order)
    got = cpu_fill_offsets(D, res, None if order == "increasing" else perm)
    assert got.nh == nh_ref, name
    np.testing.assert_array_equal(got.O, O_ref, err_msg=name)
    if order == "increasing":  # an explicit identity permutation is the same as None
        np.testing.assert_array_equal(cpu_fill_offsets(D, res, perm).O, O_ref)
    check_valid(D, res, got)


@pytest.mark.parametrize("i", range(len(CASES)), ids=[c[0] for c in CASES])
def test_strategies_and_brute_force(cases, i):
    name, res, D = cases[i]
    masks = row_masks(D, res)
    for order in ("increasing", "decreasing"):
        perm = row_order(masks, order)
        O_bf, nh_bf = brute_force(D, res, perm)
        for strategy in STRATEGIES:
            got = cpu_fill_offsets(D, res, perm, strategy=strategy)
            assert got.nh == nh_bf, (name, order, strategy)
            np.testing.assert_array_equal(got.O, O_bf, err_msg=f"{name} {order} {strategy}")
            check_valid(D, res, got)


def test_random_permutations_and_denser_rows():
    """Random row orders and denser random rows (the oracle cannot do all of these: it is tested
    against the brute force instead)."""
    rng = np.random.default_rng(7)
    for trial in range(12):
        res = (int(rng.integers(1, 250)), int(rng.integers(1, 9)), int(rng.integers(1, 9)))
        D = pack(rng.random(res[0] * res[1] * res[2]) < rng.choice([0.05, 0.3, 0.6]))
        perm = rng.permutation(res[1] * res[2])
        O_bf, nh_bf = brute_force(D, res, perm)
        for strategy in STRATEGIES:
            for capacity in (None, 1):
                got = cpu_fill_offsets(D, res, perm, capacity, strategy=strategy)
                assert got.nh == nh_bf, (trial, res, strategy, capacity)
                np.testing.assert_array_equal(got.O, O_bf)
                check_valid(D, res, got)


def test_capacity_growth(cases):
    for name, res, D in cases:
        base = cpu_fill_offsets(D, res)
        assert base.capacity >= max(1, 2 * popcount_cells(D, res[0] * res[1] * res[2]))
        for strategy in STRATEGIES:
            grown = cpu_fill_offsets(D, res, capacity=1, strategy=strategy)
            assert grown.nh == base.nh, name
            np.testing.assert_array_equal(grown.O, base.O, err_msg=name)
            assert grown.capacity >= max(1, grown.nh)
            check_valid(D, res, grown)
        if base.nh > 0:  # exactly enough: no growth
            exact = cpu_fill_offsets(D, res, capacity=base.nh)
            assert exact.capacity == base.nh
            np.testing.assert_array_equal(exact.O, base.O)
            # one slot short: doubled
            short = cpu_fill_offsets(D, res, capacity=max(1, base.nh - 1))
            np.testing.assert_array_equal(short.O, base.O)
            assert short.capacity == max(2 * max(1, base.nh - 1), base.nh) or base.nh == 1


def test_capacity_growth_large_row():
    """A single wide row needs far more than capacity 1: growth must jump straight to it."""
    res = (3000, 1, 2)
    bits = np.zeros(6000, bool)
    bits[[0, 2999, 3000, 3001, 5999]] = True
    D = pack(bits)
    got = cpu_fill_offsets(D, res, capacity=1)
    O_ref, nh_ref = fill_offsets(D, res)
    np.testing.assert_array_equal(got.O, O_ref)
    assert got.nh == nh_ref and got.capacity >= nh_ref
    check_valid(D, res, got)


def test_defaults_empty_grid_and_padding_bits():
    res = (13, 3, 3)  # 117 cells: 11 padding bits in the last word
    D = np.zeros(4, np.uint32)
    D[-1] = np.uint32(0xFFFFFFFF) & ~np.uint32((1 << (117 % 32)) - 1)  # only padding bits set
    got = cpu_fill_offsets(D, res)
    assert got.nh == 0 and got.capacity == 1 and not got.O.any()
    D[0] = 0b1011
    got = cpu_fill_offsets(D, res)
    assert got.capacity == 6  # 2 * popcount of the real cells only
    np.testing.assert_array_equal(got.O, fill_offsets(D, res)[0])


def test_accepts_views_and_integer_orders():
    _name, res, D = make_case(14)
    big = np.zeros(2 * len(D), np.uint32)
    big[::2] = D
    perm = row_order(row_masks(D, res), "decreasing")
    ref = cpu_fill_offsets(D, res, perm)
    for order in (perm.astype(np.int64), perm.astype(np.uint16), list(perm)):
        got = cpu_fill_offsets(big[::2], res, order)
        np.testing.assert_array_equal(got.O, ref.O)
        assert got.nh == ref.nh


@pytest.mark.parametrize(
    "bad_D",
    [
        np.zeros(4, np.int32),
        np.zeros(4, np.uint64),
        np.zeros(4, np.float32),
        np.zeros(3, np.uint32),
        np.zeros(5, np.uint32),
        np.zeros((2, 2), np.uint32),
        [0, 0, 0, 0],
    ],
    ids=["int32", "uint64", "float32", "short", "long", "2d", "list"],
)
def test_bad_domain_bits(bad_D):
    with pytest.raises(GridbenchError, match="domain bits D"):
        cpu_fill_offsets(bad_D, (10, 3, 4))  # 120 cells: 4 words


@pytest.mark.parametrize(
    "bad_order",
    [
        np.array([0, 1, 2, 2]),
        np.array([0, 1, 2, 4]),
        np.array([-1, 0, 1, 2]),
        np.array([0, 1, 2]),
        np.array([0, 1, 2, 3, 0]),
        np.array([0.0, 1.0, 2.0, 3.0]),
        np.array([[0, 1], [2, 3]]),
        np.array([True, False, True, False]),
    ],
    ids=["duplicate", "out_of_range", "negative", "short", "long", "float", "2d", "bool"],
)
def test_bad_permutation(bad_order):
    with pytest.raises(GridbenchError, match="row order"):
        cpu_fill_offsets(np.zeros(2, np.uint32), (10, 2, 2), bad_order)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"res": (0, 2, 2)}, "resolution"),
        ({"res": (10, 2)}, "resolution"),
        ({"res": (10.5, 2, 2)}, "resolution"),
        ({"capacity": 0}, "capacity"),
        ({"capacity": -3}, "capacity"),
        ({"capacity": 1.5}, "capacity"),
        ({"capacity": True}, "capacity"),
        ({"strategy": "fastest"}, "strategy"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {"D": np.zeros(2, np.uint32), "res": (10, 2, 2)} | kwargs
    with pytest.raises(GridbenchError, match=match):
        cpu_fill_offsets(**args)


def test_missing_extension_says_bootstrap(monkeypatch):
    monkeypatch.setitem(sys.modules, "gridbench_ref", None)  # makes `import gridbench_ref` fail
    with pytest.raises(GridbenchError, match="make bootstrap"):
        cpu_fill_offsets(np.zeros(2, np.uint32), (10, 2, 2))


def test_extension_rejects_bad_sizes_without_crashing():
    import gridbench_ref

    O = np.zeros(4, np.uint32)
    with pytest.raises(ValueError):
        gridbench_ref.fill_offsets(np.zeros(3, np.uint32), 10, 2, 2, None, O, 8)
    with pytest.raises(ValueError):
        gridbench_ref.fill_offsets(np.zeros(2, np.uint32), 10, 2, 2, np.array([0, 1, 2, 9], np.uint32), O, 8)
    with pytest.raises(ValueError):
        gridbench_ref.fill_offsets(np.zeros(2, np.uint32), 10, 2, 2, None, np.zeros(3, np.uint32), 8)
    with pytest.raises(ValueError):
        gridbench_ref.fill_offsets(np.zeros(2, np.uint32), 10, 2, 2, None, O, 0)
