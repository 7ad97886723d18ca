"""The per-drone observation layout (paper, "Environment"; DESIGN.md).

=========  =====  ============================================================
index      size   entry (positions are divided by the arena size: in [0, 1])
=========  =====  ============================================================
0–2        3      own position x, y, z
3          1      fire-below flag: a lit fire surface within ``fire_below_range``
4–6        3      position of the nearest teammate (own position when alone)
7–9        3      nearest fire known to the team (zeros while none is known)
10–57      4×12   known fires, nearest first: x, y, z (fire centre), known flag
=========  =====  ============================================================

Fires seen by any drone are known to every drone (information sharing).

With ``observe_velocity=True`` (an extension, off by default: the paper's drones have no
inertia, ours do) three entries follow: own velocity / top speed, mapped to [0, 1] by
(v / v_max + 1) / 2.
"""

from __future__ import annotations

OWN_POSITION = slice(0, 3)
FIRE_BELOW = 3
TEAMMATE_POSITION = slice(4, 7)
NEAREST_FIRE = slice(7, 10)
BASE_SIZE = 10
FIRE_SLOT_SIZE = 4


VELOCITY_SIZE = 3


def observation_size(max_visible_fires: int, observe_velocity: bool = False) -> int:
    """Length of one drone's observation: 10 + 4 per fire slot (58 for the paper's 12),
    plus 3 with ``observe_velocity``."""
    return BASE_SIZE + FIRE_SLOT_SIZE * max_visible_fires + (VELOCITY_SIZE if observe_velocity else 0)
