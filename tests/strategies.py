"""Hypothesis strategies: random valid Conro trees (no two modules overlapping)."""

from hypothesis import strategies as st

from conro_mj.robot import geometry
from conro_mj.robot.assembly import Assembly, Dock, Host, ModuleSpec
from conro_mj.robot.configuration import ORIENTATIONS


@st.composite
def random_trees(draw, max_modules=20, orientations=True, host=True):
    """A random tree: each new module's port 1 into a free port 2/3/4 of an earlier one.

    Attachments that would overlap an existing module, or put a free face against another
    module's free face (an unplanned contact the IR layer would rightly see), are skipped.
    """
    n = draw(st.integers(1, max_modules))
    ids = draw(st.lists(st.integers(1, 10_000), min_size=n, max_size=n, unique=True))
    modules, docks = [ids[0]], []
    free = {ids[0]: [2, 3, 4]}
    for mid in ids[1:]:
        options = [(m, p) for m in modules for p in free[m]]
        if not options:
            break
        parent, port = draw(st.sampled_from(options))
        orientation = draw(st.sampled_from(ORIENTATIONS)) if orientations else ORIENTATIONS[0]
        trial = Assembly(tuple(ModuleSpec(m) for m in modules + [mid]),
                         tuple(docks + [Dock(mid, parent, port, orientation)]))
        config = trial.configuration()
        if geometry.find_overlap(config) is not None or geometry.coincident_free_faces(config):
            free[parent].remove(port)
            continue
        modules.append(mid)
        docks.append(Dock(mid, parent, port, orientation))
        free[parent].remove(port)
        free[mid] = [2, 3, 4]
    host_spec = None
    if host:
        used = {(d.active, 1) for d in docks} | {(d.passive, d.port) for d in docks}
        options = [(m, p) for m in modules for p in (1, 2, 3, 4) if (m, p) not in used]
        host_spec = Host(*draw(st.sampled_from(options)))
    return Assembly(tuple(ModuleSpec(m) for m in modules), tuple(docks), host_spec)
