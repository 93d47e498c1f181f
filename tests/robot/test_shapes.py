"""Builders of the standard robots: custom IDs, host ports, loops that close."""

import pytest

from conro_mj.robot import geometry, shapes
from conro_mj.robot.assembly import AssemblyError


def test_quadruped_is_the_papers_fig9_with_custom_ids():
    q = shapes.quadruped()
    assert q.ids == [2, 7, 3, 9, 1, 5] and (q.host.module, q.host.port) == (2, 3)
    docks = {(d.active, d.passive, d.port) for d in q.docks}
    assert docks == {(2, 7, 3), (3, 7, 2), (9, 7, 4), (1, 2, 2), (5, 2, 4)}
    other = shapes.quadruped(ids=(20, 70, 30, 90, 10, 50), host=(50, 3))
    assert other.host.module == 50
    assert {(d.active, d.passive, d.port) for d in other.docks} == {
        (20, 70, 3), (30, 70, 2), (90, 70, 4), (10, 20, 2), (50, 20, 4)}


def test_hexapod_snake_and_loop_shapes():
    h = shapes.hexapod(ids=range(11, 20))
    assert len(h.modules) == 9 and len(h.docks) == 8 and h.host.module == 11
    s = shapes.snake(5, ids=[9, 8, 7, 6, 5], host=None)
    assert [(d.active, d.passive, d.port) for d in s.docks] == [
        (9, 8, 3), (8, 7, 3), (7, 6, 3), (6, 5, 3)] and s.host is None
    for n in (6, 8):
        ring = shapes.loop(n)
        assert len(ring.docks) == n
        _, errors = geometry.module_poses(ring.configuration(), ring.joint_angles())
        assert len(errors) == 1 and errors[0][1] < 1e-9 and errors[0][2] < 1e-9


def test_builders_refuse_bad_arguments():
    with pytest.raises(ValueError, match="quadruped needs 6 module ids, got 2"):
        shapes.quadruped(ids=(1, 2))
    with pytest.raises(ValueError, match="at least 4 modules"):
        shapes.loop(3)
    with pytest.raises(AssemblyError, match="host: port 3 of module 2 is already used"):
        shapes.snake(3, host=(2, 3))  # module 1's dock is in port 3 of module 2



@pytest.mark.parametrize("build,bad", [(shapes.snake, 0), (shapes.snake, 2.5), (shapes.loop, 2),
                                       (shapes.loop, "6")])
def test_a_builder_given_a_bad_size_raises_an_input_error(build, bad):
    from conro_mj.errors import InputError

    with pytest.raises(InputError):
        build(bad)
