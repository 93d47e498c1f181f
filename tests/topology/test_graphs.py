"""The Sec. 3 representations: what each can and cannot tell apart (the paper, Figs. 3-8)."""

import networkx as nx
import numpy as np
import pytest
from networkx.algorithms.isomorphism import DiGraphMatcher, GraphMatcher

from conro_mj.robot.configuration import BELLY_DOWN, BELLY_UP, Configuration, Connection
from conro_mj.topology.graphs import (
    P,
    configuration_from_matrix,
    configuration_matrix,
    connectivity_graph,
    matching_graph,
    module_digraph,
    multiconnection_digraph,
    multiport_digraph,
    port_graph,
    port_table,
    vf2pp_isomorphic,
)
from conro_mj.topology.identification import canonical_key
from tests.paper import EQ2_C, FIG9_C2
from tests.paper import S as s_block


def three(port_first: int, port_second: int, types=("conro", "conro", "conro")) -> Configuration:
    """Module 0 with module 1 docked in port_first and module 2 in port_second (cf. Fig. 4)."""
    return Configuration(
        dict(enumerate(types)),
        (Connection(1, 1, 0, port_first), Connection(2, 1, 0, port_second)),
    )


# Fig. 4: a module with one neighbour on its end face and one on a side, against one with
# neighbours on both sides. Same topology (a path through module 0), different robots.
FIG4_A = three(3, 2)
FIG4_B = three(2, 4)


def two(orientation: str) -> Configuration:
    """Fig. 7: module A (0) docked to B (1), both belly-down or A turned belly-up."""
    return Configuration({0: "conro", 1: "conro"}, (Connection(0, 1, 1, 3, orientation),))


def type_match(a, b):
    return a["type"] == b["type"]


def test_fig4_same_connectivity_graph():
    assert nx.is_isomorphic(connectivity_graph(FIG4_A), connectivity_graph(FIG4_B))
    assert canonical_key(FIG4_A) != canonical_key(FIG4_B)


def test_fig5_unlabelled_port_graphs_equal_labelled_differ():
    ga, gb = port_graph(FIG4_A), port_graph(FIG4_B)
    assert nx.is_isomorphic(ga, gb)
    port_match = nx.algorithms.isomorphism.categorical_node_match("port", None)
    assert not nx.is_isomorphic(ga, gb, node_match=port_match)


def test_fig6_multiport_digraphs_differ():
    assert not nx.is_isomorphic(multiport_digraph(FIG4_A), multiport_digraph(FIG4_B))
    relabelled = Configuration({7: "conro", 3: "conro", 5: "conro"},
                               (Connection(5, 1, 7, 3), Connection(3, 1, 7, 2)))
    assert nx.is_isomorphic(multiport_digraph(FIG4_A), multiport_digraph(relabelled))


def test_fig6a_module_digraph_is_rigid():
    g = module_digraph()
    assert sorted(g.in_degree(v) for v in g) == [0, 1, 2, 3]  # f_i has i - 1 arcs arriving
    assert sum(1 for _ in DiGraphMatcher(g, g).isomorphisms_iter()) == 1
    # the port graph keeps the module's symmetry: K4 has 4! automorphisms
    k4 = port_graph(Configuration({0: "conro"}, ()))
    assert sum(1 for _ in GraphMatcher(k4, k4).isomorphisms_iter()) == 24


def test_multiconnection_module_is_rigid():
    g = multiconnection_digraph(Configuration({0: "conro"}, ()))
    assert g.number_of_nodes() == 8
    assert sum(1 for _ in DiGraphMatcher(g, g).isomorphisms_iter()) == 1


def test_fig7_fig8_multiconnection_tells_belly_up_from_belly_down():
    down, up = two(BELLY_DOWN), two(BELLY_UP)
    assert nx.is_isomorphic(multiport_digraph(down), multiport_digraph(up))
    assert not nx.is_isomorphic(multiconnection_digraph(down), multiconnection_digraph(up))
    assert canonical_key(down) == canonical_key(up)
    assert canonical_key(down, orientations=True) != canonical_key(up, orientations=True)


def test_type_tags_distinguish_heterogeneous_modules():
    a = three(3, 2, ("conro", "heavy", "conro"))
    b = three(3, 2, ("conro", "conro", "heavy"))
    ga, gb = multiport_digraph(a), multiport_digraph(b)
    assert nx.is_isomorphic(ga, gb)
    assert not nx.is_isomorphic(ga, gb, node_match=type_match)
    assert not vf2pp_isomorphic(a, b)
    assert canonical_key(a) != canonical_key(b)


def test_matching_graph_labels():
    g = matching_graph(two(BELLY_UP), orientations=True)
    labels = sorted(nx.get_node_attributes(g, "label").values())
    assert labels.count("link|belly-up") == 1
    assert "conro|1" in labels and g.number_of_nodes() == 9


# --- the configuration matrix (Sec. 4) ---------------------------------------------------------

def test_eq2_matrix():
    c = configuration_from_matrix(EQ2_C, ids=["A", "B"])
    assert c.connections == (Connection("B", 1, "A", 3),)
    assert np.array_equal(configuration_matrix(c), EQ2_C)


def test_fig9_matrix_round_trip():
    c2 = FIG9_C2  # typed in from the paper, rows/columns 2, 7, 3, 9, 1, 5
    config = configuration_from_matrix(c2, ids=[2, 7, 3, 9, 1, 5])
    assert config.ports()[7] == [None, 3, 2, 9]
    assert config.ports()[2] == [7, 1, None, 5]
    assert np.array_equal(configuration_matrix(config), c2)


@pytest.mark.parametrize("matrix, message", [
    (np.zeros((4, 8)), "square"),
    (np.zeros((6, 6)), "4N x 4N"),
    (np.zeros((8, 8)), "not P of Eq. 1"),
    (EQ2_C * 2, "0 or 1"),
    (np.block([[P, s_block(3, 1)], [np.zeros((4, 4), int), P]]), "not symmetric"),
    (np.block([[P, s_block(3, 1) + s_block(2, 1)], [s_block(1, 3) + s_block(1, 2), P]]),
     "connected to 2 ports"),
])
def test_bad_matrices(matrix, message):
    with pytest.raises(ValueError, match=message):
        configuration_from_matrix(matrix)


def test_bad_ids():
    with pytest.raises(ValueError, match="ids has 3 entries"):
        configuration_from_matrix(EQ2_C, ids=[1, 2, 3])
    with pytest.raises(ValueError, match="distinct"):
        configuration_from_matrix(EQ2_C, ids=[1, 1])


def test_bad_configurations():
    with pytest.raises(ValueError, match="used by two connections"):
        port_table(Configuration({0: "c", 1: "c", 2: "c"},
                                 (Connection(1, 1, 0, 3), Connection(2, 1, 0, 3))))
    with pytest.raises(ValueError, match="not in modules"):
        port_table(Configuration({0: "c"}, (Connection(1, 1, 0, 3),)))
    with pytest.raises(ValueError, match="ports are 1..4"):
        port_table(Configuration({0: "c", 1: "c"}, (Connection(1, 1, 0, 5),)))
    with pytest.raises(ValueError, match="to itself"):
        port_table(Configuration({0: "c"}, (Connection(0, 1, 0, 3),)))
    with pytest.raises(ValueError, match="orientation"):
        port_table(Configuration({0: "c", 1: "c"}, (Connection(1, 1, 0, 3, "sideways"),)))
