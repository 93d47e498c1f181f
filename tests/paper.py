"""Data typed in from the paper (Eq. 1, Eq. 2, Fig. 9), shared by the test files.

Typed block by block from the paper, not computed by the code under test, so the tests that
compare against them check the code against the paper.
"""

import numpy as np

from conro_mj.robot.configuration import Configuration, Connection

# --- Eq. 1 and the S_{u,v} blocks ---------------------------------------------------------------
P_EQ1 = np.array([[0, 1, 1, 1],
                  [0, 0, 1, 1],
                  [0, 0, 0, 1],
                  [0, 0, 0, 0]])


def S(u: int, v: int) -> np.ndarray:
    """The paper's S_{u,v}: a 4x4 block with a single 1 at row u, column v (1-based)."""
    s = np.zeros((4, 4), dtype=int)
    s[u - 1, v - 1] = 1
    return s


def blocks(rows) -> np.ndarray:
    """A configuration matrix from rows of blocks: "P", 0, or (u, v) for S_{u,v}."""
    def one(b):
        if isinstance(b, str):
            return P_EQ1
        return np.zeros((4, 4), dtype=int) if b == 0 else S(*b)
    return np.block([[one(b) for b in row] for row in rows])


# --- The paper's Fig. 9: the quadruped, its plan and its matrices -------------------------------
FIG9_IDS = [2, 7, 3, 9, 1, 5]
FIG9_ORDER = [0, 2, 7, 3, 9, 1, 5]
FIG9_HOST = (2, 3)  # the host cable is on port 3 of module 2
# (active module, port 1) docked into (passive module, port)
FIG9_DOCKS = [(2, 7, 3), (3, 7, 2), (9, 7, 4), (1, 2, 2), (5, 2, 4)]
#                  0       2       7       3       9       1       5
FIG9_C1 = blocks([
    ["P",    (1, 3), 0,      0,      0,      0,      0],       # 0
    [(3, 1), "P",    (1, 3), 0,      0,      (2, 1), (4, 1)],  # 2
    [0,      (3, 1), "P",    (2, 1), (4, 1), 0,      0],       # 7
    [0,      0,      (1, 2), "P",    0,      0,      0],       # 3
    [0,      0,      (1, 4), 0,      "P",    0,      0],       # 9
    [0,      (1, 2), 0,      0,      0,      "P",    0],       # 1
    [0,      (1, 4), 0,      0,      0,      0,      "P"],     # 5
])
#                  2       7       3       9       1       5
FIG9_C2 = blocks([
    ["P",    (1, 3), 0,      0,      (2, 1), (4, 1)],  # 2
    [(3, 1), "P",    (2, 1), (4, 1), 0,      0],       # 7
    [0,      (1, 2), "P",    0,      0,      0],       # 3
    [0,      (1, 4), 0,      "P",    0,      0],       # 9
    [(1, 2), 0,      0,      0,      "P",    0],       # 1
    [(1, 4), 0,      0,      0,      0,      "P"],     # 5
])


# --- Eq. 2: module B's port 1 docked into module A's port 3 --------------------------------------
EQ2_C = np.array([
    [0, 1, 1, 1, 0, 0, 0, 0],
    [0, 0, 1, 1, 0, 0, 0, 0],
    [0, 0, 0, 1, 1, 0, 0, 0],
    [0, 0, 0, 0, 0, 0, 0, 0],
    [0, 0, 1, 0, 0, 1, 1, 1],
    [0, 0, 0, 0, 0, 0, 1, 1],
    [0, 0, 0, 0, 0, 0, 0, 1],
    [0, 0, 0, 0, 0, 0, 0, 0],
])


# The paper's Fig. 9 quadruped: module 2's port 1 into module 7's port 3; legs 3 and 9 in
# module 7's ports 2 and 4; legs 1 and 5 in module 2's ports 2 and 4.
QUADRUPED = Configuration(
    {2: "conro", 7: "conro", 3: "conro", 9: "conro", 1: "conro", 5: "conro"},
    (Connection(2, 1, 7, 3), Connection(3, 1, 7, 2), Connection(9, 1, 7, 4),
     Connection(1, 1, 2, 2), Connection(5, 1, 2, 4)),
    (2, 7, 3, 9, 1, 5),
)
