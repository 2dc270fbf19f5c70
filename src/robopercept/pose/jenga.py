"""Jenga tower bookkeeping: neighbours of a block and the target's CAD model.

Blocks are addressed by ``(level, slot)``: level 0 at the bottom, slot 0-2 across the level
(slot 1 the centre). A block's neighbourhood, as the tracker of the Jenga seed uses it: the
blocks beside it in its level (slot +-1; a centre block has two, an outer block one), and the
blocks of the levels above and below, which lie across it and hold it down. The target's
model for model-based tracking is the target and that neighbourhood as one ``.cao`` model in
the target's frame, so that the edges the tracker follows include the neighbours' (which hide
and frame the target's).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3
from robopercept.io.cao import CaoModel, cuboid_model

__all__ = [
    "Neighbourhood",
    "context_model",
    "default_target",
    "face_names",
    "neighbourhood",
    "section_model",
    "target_model",
]

Key = tuple[int, int]


@dataclass(frozen=True)
class Neighbourhood:
    """A block's neighbours by ``(level, slot)``.

    ``left``/``right``: slot - 1 / + 1 (None when that slot is empty or outside the level);
    ``above``/``below``: the present blocks of the adjacent levels.
    """

    target: Key
    left: Key | None
    right: Key | None
    above: tuple[Key, ...]
    below: tuple[Key, ...]

    def blocks(self) -> list[Key]:
        """The target first, then every neighbour."""
        side = [k for k in (self.left, self.right) if k is not None]
        return [self.target, *side, *self.above, *self.below]


def neighbourhood(present: Mapping[Key, object] | set[Key], target: Key) -> Neighbourhood:
    """The neighbourhood of ``target`` among the ``present`` blocks (keys ``(level, slot)``)."""
    keys = set(present)
    if target not in keys:
        raise InvalidInputError(f"target {target}: no such block (level, slot) in the tower")
    lv, sl = target
    side = {d: ((lv, sl + d) if (lv, sl + d) in keys else None) for d in (-1, 1)}
    above = tuple(sorted(k for k in keys if k[0] == lv + 1))
    below = tuple(sorted(k for k in keys if k[0] == lv - 1))
    return Neighbourhood(target, side[-1], side[1], above, below)


def default_target(present: Mapping[Key, object] | set[Key], levels: int) -> Key | None:
    """The target when the user names none (None when there is no such block).

    The first present centre block (slot 1) from the middle level (``levels // 2``) up.
    """
    mids = [k for k in sorted(present) if k[1] == 1 and k[0] >= levels // 2]
    return mids[0] if mids else None


def target_model(
    world_T_block: Mapping[Key, SE3],
    target: Key,
    size: tuple[float, float, float] = (0.075, 0.025, 0.015),
) -> CaoModel:
    """The target and its neighbourhood as one model in the target's frame.

    ``world_T_block`` maps ``(level, slot)`` to each present block's pose (x along its
    length); faces are named ``L{level}S{slot}_{face}`` (levels and slots as given).
    """
    nb = neighbourhood(world_T_block, target)
    t_T_w = world_T_block[target].inverse()
    out = CaoModel()
    for k in nb.blocks():
        m = cuboid_model(size, name=f"L{k[0]}S{k[1]}").transformed(t_T_w @ world_T_block[k])
        out = out.merged(m)
    return out


def section_model(
    world_T_block: Mapping[Key, SE3],
    target: Key,
    levels: int = 3,
    size: tuple[float, float, float] = (0.075, 0.025, 0.015),
) -> CaoModel:
    """Every present block within ``levels`` levels of the target, in the target's frame.

    The model the tracker follows by default: the neighbourhood alone spans 75 x 45 mm of the
    tower's face, whose pose is poorly defined at 0.3-0.45 m (1-2 mm / 1-2 deg from single
    frames at the truth pose); seven levels cut that to 0.3 mm / 0.3 deg (docs/accuracy.md).
    """
    lv = target[0]
    return _blocks_model(
        world_T_block, target, [k for k in world_T_block if abs(k[0] - lv) <= levels], size
    )


def context_model(
    world_T_block: Mapping[Key, SE3],
    target: Key,
    levels: int = 2,
    inner_levels: int | None = None,
    size: tuple[float, float, float] = (0.075, 0.025, 0.015),
) -> CaoModel:
    """The blocks around a tracked model, in the target's frame.

    Every present block within ``levels`` levels of the target that is not in the tracked
    model (the target's neighbourhood, or with ``inner_levels`` the blocks within that many
    levels): they hide parts of the model (the next level covers the top of the block above
    the target), so a tracker takes them as occluders.
    """
    lv = target[0]
    if inner_levels is None:
        inner = set(neighbourhood(world_T_block, target).blocks())
    else:
        inner = {k for k in world_T_block if abs(k[0] - lv) <= inner_levels}
    keys = [k for k in world_T_block if k not in inner and abs(k[0] - lv) <= levels]
    return _blocks_model(world_T_block, target, keys, size)


def _blocks_model(
    world_T_block: Mapping[Key, SE3],
    target: Key,
    keys: list[Key],
    size: tuple[float, float, float],
) -> CaoModel:
    """The blocks ``keys`` (target first when listed, then sorted) in the target's frame."""
    t_T_w = world_T_block[target].inverse()
    out = CaoModel()
    for k in sorted(keys, key=lambda k: (k != target, k)):
        out = out.merged(
            cuboid_model(size, name=f"L{k[0]}S{k[1]}").transformed(t_T_w @ world_T_block[k])
        )
    return out


def face_names(model: CaoModel) -> list[str]:
    """Names of the model's faces from points (for checks and reports)."""
    return [f.name or "" for f in model.point_faces]
