"""Stand-ins made in chunks: the closed-form lattice equals `box_lattice` and a chunked statue
equals the one-shot one, bit for bit."""

import numpy as np
import pytest

from harness.scenes.primitives import box_lattice, lattice_faces, lattice_vertex_count, lattice_vertices
from harness.scenes.statues import SHAPES, statue


@pytest.mark.parametrize("n", [(1, 1, 1), (2, 1, 1), (1, 3, 2), (5, 7, 3), (4, 4, 9), (13, 2, 1)])
def test_the_closed_form_lattice_is_box_lattice(n):
    verts, faces = box_lattice(*n)
    assert lattice_vertex_count(*n) == len(verts)
    for begin, end in ((0, len(verts)), (len(verts) // 3, len(verts)), (1, len(verts) // 2)):
        assert np.array_equal(lattice_vertices(n, begin, end).view(np.uint64), verts[begin:end].view(np.uint64))
    for chunk in (1, 7, 1 << 21):
        got = np.full((len(faces), 3), -1, np.int64)
        for at, part in lattice_faces(n, chunk):
            assert part.dtype == np.uint32
            got[at : at + len(part)] = part
        assert np.array_equal(got, faces)


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize(("n", "chunk"), [(3000, 1 << 21), (20000, 997)])
def test_a_chunked_statue_is_the_one_shot_statue(name, n, chunk):
    whole = statue(name, n, np.random.default_rng([0, 2]), chunk=chunk, one_shot=True)
    parts = statue(name, n, np.random.default_rng([0, 2]), chunk=chunk, face_chunk=1001)
    assert parts[2] == whole[2] == len(parts[1])
    assert np.array_equal(parts[0].view(np.uint32), whole[0].view(np.uint32))
    assert parts[1].dtype == np.uint32 and np.array_equal(parts[1], whole[1])
