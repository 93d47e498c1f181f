"""Hypothesis strategies that mutate valid assembly JSON: keys deleted, renamed or retyped,
values out of range, nesting changed, huge numbers, unicode, deep nesting."""

from __future__ import annotations

import copy

from hypothesis import strategies as st

from conro_mj.robot import shapes

BASES = {
    "quadruped": shapes.quadruped().to_json(),
    "loop6": shapes.loop(6).to_json(),
    "snake3": {**shapes.snake(3).to_json(),
               "spare": [{"id": 12, "position": [0.3, 0.0, 0.02], "euler_deg": [0, 0, 90]}],
               "joints": {"2": {"yaw": 10, "pitch": -20}}, "euler_deg": [180, 0, 0]},
}

ODD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-2**70, 2**70),
    st.sampled_from([0, -1, 1, 4, 5, 65535, 65536, 2**63, 10**400, -10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 5e-324, 1e-300]),
    st.text(max_size=12),
    st.sampled_from(["", "belly-up", "belly-sideways", "conro", "\u00e9", "\U0001F916", "\ud800",
                     "1", "7", "\x00", "port"]),
    st.lists(st.integers(-5, 5), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(-5, 5), max_size=3),
)
DEEP = "\u2063deep nesting\u2063"  # placeholder for a value nested thousands of lists deep
ODD_KEYS = st.one_of(st.text(max_size=8), st.sampled_from(
    ["id", "Id", "modules ", "docks", "port", "yaw", "\u00e9", "\U0001F916", "\ud800", ""]))


def _paths(node, prefix=()):
    """Every path (tuple of keys/indices) into a JSON tree, the root included."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _get(node, path):
    for p in path:
        node = node[p]
    return node


def _set(root, path, value):
    if not path:
        return value
    _get(root, path[:-1])[path[-1]] = value
    return root


@st.composite
def mutation(draw, tree):
    """One random edit of a JSON tree (a deep copy is edited)."""
    tree = copy.deepcopy(tree)
    paths = list(_paths(tree))
    path = draw(st.sampled_from(paths))
    node = _get(tree, path)
    if DEEP in str(tree):  # an earlier edit nested a value deeply: keep it the last one
        return tree
    kind = draw(st.sampled_from(["delete", "rename", "retype", "wrap_list", "wrap_dict",
                                 "unwrap", "deep", "add_key", "duplicate"]))
    if kind == "delete" and path:
        parent = _get(tree, path[:-1])
        del parent[path[-1]]
        return tree
    if kind == "rename" and path and isinstance(path[-1], str):
        parent = _get(tree, path[:-1])
        parent[draw(ODD_KEYS)] = parent.pop(path[-1])
        return tree
    if kind == "wrap_list":
        return _set(tree, path, [node])
    if kind == "wrap_dict":
        return _set(tree, path, {draw(ODD_KEYS): node})
    if kind == "unwrap" and isinstance(node, (list, dict)) and node:
        inner = node[0] if isinstance(node, list) else next(iter(node.values()))
        return _set(tree, path, inner)
    if kind == "deep":  # filled in as text by mutated_json (too deep for copy and json)
        return _set(tree, path, DEEP)
    if kind == "add_key" and isinstance(node, dict):
        node[draw(ODD_KEYS)] = draw(ODD_VALUES)
        return tree
    if kind == "duplicate" and isinstance(node, list) and node:
        node.append(copy.deepcopy(node[draw(st.integers(0, len(node) - 1))]))
        return tree
    return _set(tree, path, draw(ODD_VALUES))  # retype (and the fallback of every kind)


@st.composite
def mutated_json(draw):
    """The JSON text of a valid base assembly after one to three random edits."""
    import json

    tree = BASES[draw(st.sampled_from(sorted(BASES)))]
    for _ in range(draw(st.integers(1, 3))):
        tree = draw(mutation(tree))
    text = json.dumps(tree)
    depth = draw(st.sampled_from([50, 500, 5000]))
    return text.replace(json.dumps(DEEP), "[" * depth + "1" + "]" * depth)
