"""Gait synthesis from structure: determinism, ID-freedom, templates, parameters."""

import math
import random

import numpy as np
import pytest

from conro_mj.control.gait import run_gait
from conro_mj.control.synthesis import BEHIND_STEP_M, SynthParams, analyse, mirror, synthesize
from conro_mj.robot import shapes
from conro_mj.robot.configuration import Configuration, Connection
from conro_mj.runs.atlas import shapes_of
from conro_mj.runs.pipeline import discover_links, sense
from conro_mj.topology.canonical import canonical_key
from conro_mj.topology.enumerate import from_configuration, random_tree, relabelled, ring
from conro_mj.topology.graphs import connectivity_graph


def role_graph(config: Configuration, roles: dict[int, str]) -> set:
    """The connections written with role names: equal sets = the same roles at the same
    physical positions (role names are unique, ports are physical)."""
    out = set()
    for c in config.connections:
        a, b = (roles[c.a], c.port_a), (roles[c.b], c.port_b)
        out.add(tuple(sorted((a, b))))
    return out


def discovered(assembly):
    """Settle, sense and discover: the configuration synthesis sees (no plan in it)."""
    sensed = sense(assembly, settle_s=0.2)
    return sensed, discover_links(sensed).configuration()


def test_synthesis_is_deterministic_and_gives_every_module_a_unique_role():
    for seed in range(5):
        config = random_tree(9, seed)
        a, b = synthesize(config), synthesize(config)
        assert a == b
        assert set(a.roles) == set(config.modules)
        assert len(set(a.roles.values())) == len(a.roles)
        assert set(a.gait.roles) == set(a.roles.values())
        assert a.gait.heading_role in a.gait.roles


def test_synthesis_reads_only_the_discovered_configuration():
    assembly = shapes.quadruped(ids=(20, 70, 30, 90, 10, 50), host=(50, 3))
    _, found = discovered(assembly)
    plan = assembly.configuration()
    from_found, from_plan = synthesize(found), synthesize(plan)
    assert from_found.gait == from_plan.gait
    assert from_found.roles == {m: from_plan.roles[m] for m in from_found.roles}


@pytest.mark.parametrize("seed", range(6))
def test_relabelled_and_shuffled_trees_get_the_same_roles_and_gait(seed):
    config = random_tree(3 + 2 * seed, seed)
    base = synthesize(config)
    for k in range(3):
        other = relabelled(config, seed * 10 + k)
        syn = synthesize(other)
        assert syn.gait == base.gait
        assert role_graph(other, syn.roles) == role_graph(config, base.roles)


def test_rehosted_copies_get_the_same_roles_and_gait():
    config = random_tree(6, 3)
    assembly = from_configuration(config)
    used = {(d.active, 1) for d in assembly.docks} | {(d.passive, d.port) for d in assembly.docks}
    free = [(m, p) for m in assembly.ids for p in (1, 2, 3, 4) if (m, p) not in used]
    results = []
    for host in free[:3]:
        _, found = discovered(from_configuration(config, host=host))
        syn = synthesize(found)
        results.append((syn.gait, role_graph(found, syn.roles)))
    assert all(r == results[0] for r in results)


def test_a_relabelled_copy_walks_the_identical_distance():
    config = random_tree(5, 11)
    distances = []
    for c in (config, relabelled(config, 4)):
        sensed, found = discovered(from_configuration(c))
        syn = synthesize(found)
        distances.append(run_gait(sensed.sim, syn.gait, syn.roles, 1.0).distance_m)
    assert distances[0] == distances[1]


def _wave_vector(w):
    """A joint wave as (offset, complex amplitude): equal = the same motion."""
    return (w.offset, w.amplitude * complex(math.cos(2 * math.pi * w.phase),
                                            math.sin(2 * math.pi * w.phase)))


def _mirror_role(role):
    return "_".join({"left": "right", "right": "left"}.get(x, x) for x in role.split("_"))


@pytest.mark.parametrize("seed", range(8))
def test_a_mirror_image_gets_the_mirrored_gait(seed):
    config = random_tree(4 + seed, 100 + seed)
    other = mirror(config)  # the same module IDs, ports 2 and 4 swapped
    if canonical_key(other) == canonical_key(config):
        pytest.skip("a shape that is its own mirror image")
    a, b = synthesize(config), synthesize(other)
    assert b.roles == {m: _mirror_role(r) for m, r in a.roles.items()}
    assert b.gait.heading_deg == pytest.approx(-a.gait.heading_deg, abs=1e-9)
    assert (b.gait.period, b.gait.rolls) == (a.gait.period, a.gait.rolls)
    for m, role in a.roles.items():
        wa, wb = a.gait.roles[role], b.gait.roles[b.roles[m]]
        oa, za = _wave_vector(wa["pitch"])
        ob, zb = _wave_vector(wb["pitch"])
        assert ob == pytest.approx(oa, abs=1e-12) and abs(zb - za) < 1e-9
        oa, za = _wave_vector(wa["yaw"])
        ob, zb = _wave_vector(wb["yaw"])
        assert ob == pytest.approx(-oa, abs=1e-12) and abs(zb + za) < 1e-9
    assert [lb.side for lb in b.structure.limbs] == [
        {"left": "right", "right": "left"}.get(lb.side, lb.side) for lb in a.structure.limbs]


def _spine_with_one_limb(port):
    """A spine of three straight modules, one limb docked into the middle cube's port 2 or
    port 4: the same shape on either side, mirror images of each other."""
    return Configuration({0: "conro", 1: "conro", 2: "conro", 3: "conro"}, (
        Connection(1, 1, 0, 3), Connection(2, 1, 1, 3), Connection(3, 1, 1, port)))


def test_a_mirror_image_walks_a_mirrored_path_of_the_same_length():
    # (on contact-rich shapes float rounding, which is not mirror-symmetric, can grow over
    # a run; this one stays exact)
    runs = []
    for config in (_spine_with_one_limb(2), _spine_with_one_limb(4)):
        sensed, found = discovered(from_configuration(config))
        syn = synthesize(found)
        runs.append(run_gait(sensed.sim, syn.gait, syn.roles, 2.0))
    assert runs[0].displacement_m > 0.01
    assert runs[1].displacement_m == pytest.approx(runs[0].displacement_m, rel=1e-6)
    assert runs[1].distance_m == pytest.approx(runs[0].distance_m, rel=1e-6)


def test_a_single_limb_steps_at_the_same_phase_on_either_side():
    phases = []
    for port in (2, 4):
        syn = synthesize(_spine_with_one_limb(port))
        (limb,) = syn.structure.limbs
        phases.append((limb.side, syn.gait.roles[syn.roles[3]]["pitch"].phase
                       - syn.gait.roles[syn.roles[1]]["pitch"].phase))
    assert {side for side, _ in phases} == {"left", "right"}
    assert _same_phase(phases[0][1], phases[1][1])


def _limb_pitch_phases(syn):
    """(spine index, side) -> step phase of the limb root's pitch."""
    out = {}
    for k, limb in enumerate(syn.structure.limbs):
        root = syn.gait.roles[f"limb_{k}_{limb.side}_0"]
        out[(limb.spine_index, limb.side)] = root["pitch"].phase
    return out


def _same_phase(a, b):
    return math.isclose((a - b + 0.5) % 1.0, 0.5, abs_tol=1e-9)


def _antiphase(a, b):
    return math.isclose((a - b) % 1.0, 0.5, abs_tol=1e-9)


def test_quadruped_trots_left_right_in_antiphase():
    syn = synthesize(shapes.quadruped().configuration())
    assert syn.structure.spine == (2, 7) and len(syn.structure.limbs) == 4
    ph = _limb_pitch_phases(syn)
    assert _antiphase(ph[(0, "left")], ph[(0, "right")])
    assert _antiphase(ph[(1, "left")], ph[(1, "right")])
    assert _same_phase(ph[(0, "left")], ph[(1, "right")])  # diagonal pairs together: a trot
    assert _same_phase(ph[(0, "right")], ph[(1, "left")])


def test_hexapod_walks_on_tripods():
    syn = synthesize(shapes.hexapod().configuration())
    assert syn.structure.spine == (1, 2, 3)
    ph = _limb_pitch_phases(syn)
    tripod_a = [ph[(0, "left")], ph[(1, "right")], ph[(2, "left")]]
    tripod_b = [ph[(0, "right")], ph[(1, "left")], ph[(2, "right")]]
    assert all(_same_phase(tripod_a[0], x) for x in tripod_a)
    assert all(_same_phase(tripod_b[0], x) for x in tripod_b)
    assert _antiphase(tripod_a[0], tripod_b[0])


def test_a_snake_has_no_limbs_and_leads_with_its_passive_end():
    syn = synthesize(shapes.snake(6).configuration())
    st = syn.structure
    assert st.limbs == () and not st.ring and st.spine == (6, 5, 4, 3, 2, 1)
    assert list(syn.roles.values()) == [f"spine_{i}" for i in range(6)]
    assert abs(syn.gait.heading_deg) == 180.0 and not syn.gait.rolls


def test_a_chain_shaped_tree_leaves_the_modules_off_its_spine_behind():
    # of the best-scoring spines, each both ways, a chain takes one with the modules off it
    # behind (under the lead rule alone they were ahead in some of these trees)
    def along(st, ms):
        fx, fy = st.forward
        return sum(st.pose[m][0] * fx + st.pose[m][1] * fy for m in ms) / len(ms)

    chains = [c for c in shapes_of(5)
              if max(d for _, d in connectivity_graph(c).degree) <= 2]
    assert len(chains) == 150  # the chain-shaped trees of the choice set (docs/synthesis.md)
    for c in chains:
        st = analyse(c)
        rest = [m for m in c.modules if m not in st.spine]
        if rest:
            assert along(st, rest) - along(st, st.spine) < BEHIND_STEP_M / 2


def test_a_girdle_holds_still_where_its_limb_outweighs_the_spine():
    # trees with one limb, docked into a side port of a spine cube: the spine's yaw swings it
    # when it has no more modules than the spine, and holds still when it has more
    seen = {True: 0, False: 0}
    for c in shapes_of(5):
        syn = synthesize(c)
        st = syn.structure
        if len(st.limbs) != 1 or st.limbs[0].side == "axial" or st.limbs[0].port == 1:
            continue
        heavy = len(st.limbs[0].modules) > len(st.spine)
        swings = [syn.gait.roles[syn.roles[m]]["yaw"].amplitude != 0 for m in st.spine]
        assert any(swings) != heavy
        seen[heavy] += 1
    assert seen[True] > 0 and seen[False] > 0


def test_a_long_limbs_further_modules_step_smaller_and_a_short_limbs_hold_still():
    # beyond a limb's root, modules lying across the heading step at deep_step x the root's
    # amplitudes in a limb of at least deep_limb_modules modules, and hold still in shorter
    # limbs; modules lying along the heading there hold still either way
    p = SynthParams()
    lift = math.radians(p.lift_deg)
    seen = {True: 0, False: 0}
    for c in shapes_of(6):
        syn = synthesize(c)
        st = syn.structure
        fx, fy = st.forward
        for limb in st.limbs:
            long_limb = len(limb.modules) >= p.deep_limb_modules
            for m in limb.modules[1:]:
                a = st.pose[m][2]
                across = abs(math.cos(a) * fx + math.sin(a) * fy) <= 0.5
                w = syn.gait.roles[syn.roles[m]]
                steps = long_limb and across
                assert math.isclose(abs(w["pitch"].amplitude),
                                    p.deep_step * lift if steps else 0.0, abs_tol=1e-12)
                assert (w["yaw"].amplitude != 0) == steps
                seen[long_limb] += across
    assert seen[True] > 0 and seen[False] > 0


@pytest.mark.parametrize("n", [6, 7])
def test_a_larger_legged_robot_shrinks_its_spine_wave(n):
    # the pitch wave of a spine with limbs is legged_pitch_deg up to legged_modules modules
    # and shrinks as (legged_modules / n)^0.7 beyond
    p = SynthParams()
    factor = min(1.0, (p.legged_modules / n) ** 0.7)
    assert (factor < 1.0) == (n > p.legged_modules)
    flat = SynthParams(legged_modules=100.0)
    checked = 0
    for c in shapes_of(n)[:150]:
        syn, ref = synthesize(c), synthesize(c, flat)
        st = syn.structure
        if not st.limbs:
            continue
        fx, fy = st.forward
        for m in st.spine:
            a = st.pose[m][2]
            if abs(math.cos(a) * fx + math.sin(a) * fy) > 0.5:
                role = syn.roles[m]
                got = syn.gait.roles[role]["pitch"].amplitude
                want = ref.gait.roles[ref.roles[m]]["pitch"].amplitude * factor
                assert math.isclose(got, want, abs_tol=1e-12), (role, got, want)
                checked += got != 0.0
    assert checked > 0


def test_a_cube_with_limbs_on_both_sides_keeps_its_pitch_when_its_girdle_holds_still():
    # the paired amplitude (a pitch wave would break the two sides' symmetry) holds at a cube
    # with a left and a right limb, also where a heavy limb there stops the girdle's swing
    paired = math.radians(7.0)
    p = SynthParams(paired_pitch_deg=7.0)
    found = 0
    for c in shapes_of(6):
        syn = synthesize(c, p)
        st = syn.structure
        for i in {limb.spine_index for limb in st.limbs}:
            at = [limb for limb in st.limbs if limb.spine_index == i]
            if ({limb.side for limb in at} >= {"left", "right"}
                    and all(limb.port != 1 for limb in at)
                    and any(len(limb.modules) > len(st.spine) for limb in at)):
                found += 1
                waves = [syn.gait.roles[syn.roles[m]] for m in st.spine]
                assert any(math.isclose(abs(w["pitch"].amplitude), paired)
                           and w["yaw"].amplitude == 0 for w in waves)
    assert found > 0


def test_a_ring_rolls():
    for n in (4, 6, 8):
        syn = synthesize(ring(n))
        assert syn.structure.ring and syn.gait.rolls and len(syn.roles) == n
        for waves in syn.gait.roles.values():
            assert math.isclose(waves["pitch"].offset, math.radians(-360.0 / n))


@pytest.mark.parametrize("name", ["loop6", "loop8"])
def test_the_catalog_rings_roll_forward_on_their_synthesized_gait(name):
    """Six-ring on two waves (one only rocks it), eight-ring on one: both along the heading,
    10 s from the catalog's start, at least 40% of the catalog gait (the issue's zero-shot
    bar)."""
    from conro_mj.control import catalog as cat
    from conro_mj.runs import pipeline

    catalog = cat.load_catalog()
    a = cat.find(catalog, name).assembly
    ref = pipeline.walk(a, 10.0, catalog).walk.distance_m
    w = pipeline.walk(a, 10.0, catalog, gait_source="synthesized").walk
    assert not w.tipped and w.distance_m >= 0.4 * ref


def test_loops_and_extra_links_fall_back_to_a_spanning_tree():
    tree = shapes.hexapod().configuration()
    # an extra passive-to-passive link between two legs' free ports
    extra = Configuration(tree.modules, tree.connections + (Connection(4, 3, 6, 3),))
    a, b = synthesize(extra), synthesize(relabelled(extra, 2))
    assert a.gait == b.gait and len(a.roles) == 9


def test_sizes_from_one_to_a_hundred_modules():
    one = synthesize(Configuration({5: "conro"}, ()))
    assert one.roles == {5: "spine_0"}
    long = synthesize(shapes.snake(100).configuration())
    assert len(long.structure.spine) == 100
    big = synthesize(random_tree(100, random.Random(1)))
    assert len(big.roles) == 100


def test_params_vector_round_trip_and_bounds():
    p = SynthParams()
    v = p.to_vector()
    assert len(v) == len(SynthParams.names()) and SynthParams.from_vector(v) == p
    lo, hi = SynthParams.bounds()
    assert np.all(lo <= v) and np.all(v <= hi) and np.all(lo < hi)
    clipped = SynthParams.from_vector(hi + 10.0)
    assert np.array_equal(clipped.to_vector(), hi)


def test_analyse_gives_sides_and_places_of_limbs():
    st = analyse(shapes.hexapod().configuration())
    assert [(limb.spine_index, limb.side) for limb in st.limbs] == [
        (0, "left"), (0, "right"), (1, "left"), (1, "right"), (2, "left"), (2, "right")]
    assert {limb.port for limb in st.limbs} == {2, 4}


def test_every_synthesized_wave_stays_in_the_joint_range():
    lo, hi = SynthParams.bounds()
    extreme = [SynthParams.from_vector(hi), SynthParams.from_vector(lo)]
    for p in extreme:
        for config in (ring(4), ring(5), random_tree(12, 7), shapes.hexapod().configuration()):
            for waves in synthesize(config, p).gait.roles.values():
                for w in waves.values():
                    assert abs(w.offset) + abs(w.amplitude) <= math.radians(90.0) + 1e-12


def test_the_walked_synthesized_gait_does_not_depend_on_the_plan():
    """Discovery, identification and synthesis run with the plan, the layout, power and latch
    state hidden (tests/truth.py), and the gait they choose is the one synthesized from the
    plan's own configuration: the chain sees only what the IR links and messages carry."""
    from conro_mj.runs import pipeline
    from conro_mj.sense.discovery import run_discovery
    from conro_mj.topology.identification import Catalog, identify
    from tests.truth import hidden_truth

    assembly = from_configuration(random_tree(6, 3))
    sensed = sense(assembly, settle_s=0.2)
    powered = sensed.robot.docked_ids  # the world's: who has power at power-up
    with hidden_truth():
        found = run_discovery(sensed.links, powered)
        gait, mapping, source = pipeline.choose_gait(found, identify(found, Catalog()), "auto")
    planned = synthesize(assembly.configuration())
    assert source == "synthesized"
    assert gait == planned.gait and mapping == planned.roles


def test_two_modules_in_the_side_ports_of_one_cube_form_a_straight_spine():
    # module 1 docks into port 2 and module 2 into port 4 of module 0: 1 and 2 in line, 0 a leg
    t = Configuration({0: "conro", 1: "conro", 2: "conro"},
                      (Connection(1, 1, 0, 2), Connection(2, 1, 0, 4)))
    st = analyse(t)
    assert set(st.spine) == {1, 2} and len(st.limbs) == 1
    leg = st.limbs[0]
    assert leg.modules == (0,) and leg.port == 1 and leg.side in ("left", "right")
    syn = synthesize(t)
    assert syn.gait.roles[syn.roles[0]]["pitch"].amplitude > 0  # the leg steps


def _waves_by_position(assembly, syn):
    """Each module's (yaw, pitch) waves keyed by its place along the chain from its passive
    end (module k's active port docks into module k+1's port 3, so id order for a snake)."""
    return [syn.gait.roles[syn.roles[m]] for m in assembly.ids]


def test_a_long_straight_chain_sidewinds_whatever_its_labels_and_host():
    p = SynthParams()
    n = int(p.sidewind_modules)
    short = synthesize(shapes.snake(n - 1).configuration())
    assert short.gait.period == p.period_s  # below the threshold: the caterpillar
    base_asm = shapes.snake(n)
    base = synthesize(base_asm.configuration())
    g = base.gait
    assert g.period == p.sidewind_period_s and g.heading_deg == 90.0
    lag = p.sidewind_lag
    for k, w in enumerate(_waves_by_position(base_asm, base)):
        assert math.isclose(w["yaw"].phase, (-k * lag) % 1.0, abs_tol=1e-12)
        assert math.isclose(w["pitch"].phase, (-k * lag + 0.25) % 1.0, abs_tol=1e-12)
        assert math.isclose(w["yaw"].amplitude, math.radians(p.sidewind_yaw_deg))
    ids = [3 * k + 7 for k in range(n)]
    for asm in (shapes.snake(n, ids=ids), shapes.snake(n, host=(n, 1)),
                shapes.snake(n, ids=ids[::-1], host=(ids[-1], 2))):
        _, found = discovered(asm)
        syn = synthesize(found)
        assert _waves_by_position(asm, syn) == _waves_by_position(base_asm, base)
    # a chain with a turn (one module docked into a side port) does not sidewind
    bent = Configuration({m: "conro" for m in range(1, n + 1)},
                         tuple(Connection(m, 1, m + 1, 2 if m == n // 2 else 3)
                               for m in range(1, n)))
    assert synthesize(bent).gait.period == p.period_s


def test_sidewinding_moves_a_long_chain_without_tipping():
    n = int(SynthParams().sidewind_modules)
    sensed, found = discovered(shapes.snake(n))
    syn = synthesize(found)
    w = run_gait(sensed.sim, syn.gait, syn.roles, 6.0)
    assert not w.tipped and w.displacement_m > 0.5
