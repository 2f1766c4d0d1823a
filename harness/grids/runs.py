"""Run lists: a grid's reference lists stored as runs of consecutive triangle ids (trace option
`lists="runs"`, variant suffix `+runs`), for the layouts whose lists are one array of starts over L
(compressed: H, rank: C).

Each list is sorted by triangle id and each maximal run of consecutive ids becomes one uint32 word
`start | (len - 1) << id_bits`, where `id_bits` (`id_bits`) is the bits of the largest triangle id
(at least `MIN_ID_BITS`); a run longer than 2^(32 - id_bits) ids is split. The list starts then
count words (`RunLists`).
The walks read a cell's words through kernels/trace_grid.h `tr_ref_next` and test the same ids, and
their tie rule (equal t: the smaller id) does not depend on the order, so hits and counters are
those of the plain lists.

`run_lists` is the numpy reference (a lexsort of (list, id), then run detection); `run_lists_on_device`
the device stages of kernels/build_runs.cl: sort_lists, count_runs, scan_runs, write_runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import GridbenchError

MAX_ID_BITS = 31  # at least one bit of run length
# The id bits are a compile-time constant of the walks and of the build: one width for every mesh
# up to 2^20 triangles lets one program per walk serve all of them, and its words still hold runs
# of 2^12 ids, longer than any cell's list at the paper's densities.
MIN_ID_BITS = 20


def id_bits(n_triangles: int) -> int:
    """Bits of the largest triangle id, at least `MIN_ID_BITS`; the rest of a word holds the run length."""
    bits = max(MIN_ID_BITS, (max(n_triangles, 1) - 1).bit_length())
    if bits > MAX_ID_BITS:
        raise GridbenchError(f"{n_triangles} triangles need {bits}-bit ids: run lists hold at most {MAX_ID_BITS}")
    return bits


@dataclass(frozen=True, eq=False)
class RunLists:
    """starts: the list starts over `words` (one more than the lists, starts[-1] = len(words));
    words: run words, each list's runs in ascending id order."""

    starts: np.ndarray
    words: np.ndarray
    id_bits: int

    def lists(self) -> list[np.ndarray]:
        """Each list's ids, runs expanded (ascending)."""
        first = self.words & np.uint32((1 << self.id_bits) - 1)
        length = (self.words >> np.uint32(self.id_bits)).astype(np.int64) + 1
        out = []
        for b, e in zip(self.starts[:-1], self.starts[1:], strict=True):
            runs = [np.arange(f, f + n, dtype=np.uint32) for f, n in zip(first[b:e], length[b:e], strict=True)]
            out.append(np.concatenate(runs) if runs else np.zeros(0, np.uint32))
        return out


def run_lists(starts: np.ndarray, L: np.ndarray, bits: int) -> RunLists:
    """The numpy reference: the lists L[starts[i], starts[i + 1]) as run words."""
    starts = np.asarray(starts, np.int64)
    heads = len(starts) - 1
    head = np.repeat(np.arange(heads), np.diff(starts))
    order = np.lexsort((L, head))
    ids, head = L[order].astype(np.int64), head[order]
    n = len(ids)
    # maximal runs: a new one where the list changes or the id is not the previous plus one
    new_run = np.ones(n, bool)
    new_run[1:] = (head[1:] != head[:-1]) | (ids[1:] != ids[:-1] + 1)
    run_start = np.maximum.accumulate(np.where(new_run, np.arange(n), 0)) if n else np.zeros(0, np.int64)
    new_word = (np.arange(n) - run_start) % (1 << (32 - bits)) == 0  # split after 2^(32 - bits) ids
    first = np.flatnonzero(new_word)
    length = np.diff(np.append(first, n))
    words = (ids[first] | ((length - 1) << bits)).astype(np.uint32)
    counts = np.bincount(head[first], minlength=heads)
    return RunLists(np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32), words, bits)


@dataclass(frozen=True, eq=False)
class DeviceRuns:
    """Run lists made on the device: their buffers, the word count and each stage's seconds."""

    starts: object  # cl.Buffer, heads + 1 words
    words: object  # cl.Buffer, max(nwords, 1) words
    nwords: int
    seconds: dict[str, float]


def run_lists_on_device(dev, starts, heads: int, L, bits: int) -> DeviceRuns:
    """The device stages on the plain lists' buffers (`starts`: heads + 1 words over L), which they
    leave unchanged: sort_lists (a sorted copy of L), count_runs (words per list), scan_runs (the
    project's scan: the word starts) and write_runs."""
    from harness.cl import StageTimes
    from harness.grids.stages import prefix_sum, tri_wg

    prog = dev.program("build_runs.cl", {"ID_BITS": bits})
    times = StageTimes()
    nl = int(dev.read(starts, heads + 1)[-1])
    S = dev.buffer(4 * nl)
    wg, h, nh = tri_wg(dev), starts, np.uint32(heads)
    dev.launch(times, "sort_lists", prog.sort_lists, heads, wg, h, nh, L, S)
    w = dev.buffer(4 * (heads + 1))
    dev.launch(times, "count_runs", prog.count_runs, max(heads, 1), wg, h, nh, S, w)
    nwords = prefix_sum(dev, times, prog, w, heads + 1, "scan_runs")  # at most NL: no overflow
    R = dev.buffer(4 * nwords)
    dev.launch(times, "write_runs", prog.write_runs, heads, wg, h, nh, S, w, R)
    return DeviceRuns(w, R, nwords, times.seconds())
