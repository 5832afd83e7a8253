"""Formation graphs: who follows whom, rooted at the virtual leader.

Each follower has one link: an l-psi link to one robot (distance ``l`` and bearing ``psi``
of its hand point in that robot's frame), or an l-l link to two robots (distances from their
centres to its hand point). A followed robot is the virtual leader (named ``leader``) or
another follower, listed before or after it. Every follower must lead back to the leader
(no cycles) and follow known robots only; :attr:`FormationGraph.order` puts each follower
after the robots it follows.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from dataclasses import dataclass

from formation_mpc.core.errors import ConfigurationError

__all__ = ["LEADER", "FormationGraph", "Link", "graph_problems", "ref_problems"]

#: The name by which links refer to the virtual leader.
LEADER = "leader"
#: Most robot names a message lists.
_MAX_SHOWN = 12


def ref_problems(
    follower: str, refs: tuple[str, ...], known: Sequence[str] | None = None
) -> list[str]:
    """What is wrong with the robots ``follower`` follows, one message per problem.

    The same robot twice, the follower itself or, given the ``known`` followers, a robot that
    is neither the leader nor one of them.
    """
    problems: list[str] = []
    if len(set(refs)) != len(refs):
        problems.append(
            f"the two leaders must differ, got {list(refs)}; an l-l link keeps distances to "
            "two different robots"
        )
    names = [LEADER, *(known or ())]
    for ref in refs:
        if ref == follower and follower != LEADER:
            problems.append(f"{follower} cannot follow itself; name the leader or another follower")
        elif known is not None and ref not in names:
            close = difflib.get_close_matches(ref, names, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            shown = ", ".join(
                names if len(names) <= _MAX_SHOWN else [*names[: _MAX_SHOWN - 1], "..."]
            )
            problems.append(f"follows unknown robot {ref!r}{hint} (known: {shown})")
    return problems


def _cycles(refs: dict[str, tuple[str, ...]]) -> list[list[str]]:
    """The cycles of the follow relation (each once, as a path ``a -> b -> ... -> a``)."""
    state: dict[str, int] = {}
    cycles: list[list[str]] = []
    seen: set[frozenset[str]] = set()
    for root in refs:
        if state.get(root):
            continue
        stack: list[tuple[str, int]] = [(root, 0)]
        path: list[str] = []
        while stack:
            node, k = stack.pop()
            if k == 0:
                state[node] = 1
                path.append(node)
            nexts = [r for r in refs.get(node, ()) if r in refs]
            if k < len(nexts):
                stack.append((node, k + 1))
                nxt = nexts[k]
                if state.get(nxt) == 1:
                    cycle = path[path.index(nxt) :]
                    key = frozenset(cycle)
                    if key not in seen:
                        seen.add(key)
                        cycles.append([*cycle, nxt])
                elif not state.get(nxt):
                    stack.append((nxt, 0))
            else:
                state[node] = 2
                path.pop()
    return cycles


def graph_problems(links: Sequence[tuple[str, tuple[str, ...]]]) -> list[tuple[int, str, str]]:
    """Every problem of a formation's links, given as ``(follower, refs)`` in order.

    Followers named as the virtual leader, links naming the same robot twice, the follower
    itself or an unknown robot; if there are none, the cycles of the links (each once, from
    the first follower listed on it). Names are taken as unique.

    Returns:
        ``(index, key, message)``: the link's position, ``"name"`` (its follower's name) or
        ``"refs"`` (the robots it follows), and what is wrong.
    """
    names = [name for name, _ in links]
    problems: list[tuple[int, str, str]] = []
    for i, (name, refs) in enumerate(links):
        if name == LEADER:
            problems.append(
                (
                    i,
                    "name",
                    f"{LEADER!r} is the virtual leader's name; give the follower another name",
                )
            )
        problems += [(i, "refs", p) for p in ref_problems(name, refs, names)]
    if problems:
        return problems
    index = {name: i for i, name in reversed(list(enumerate(names)))}
    for cycle in _cycles(dict(links)):
        first = min(cycle[:-1], key=lambda name: index[name])
        k = cycle.index(first)  # the path starts at the first follower listed, for a stable message
        path = [*cycle[k:-1], *cycle[:k], first]
        problems.append(
            (
                index[first],
                "refs",
                "the links form a cycle (" + " -> ".join(path) + "); every follower must lead "
                "back to the leader through the robots it follows",
            )
        )
    return problems


@dataclass(frozen=True)
class Link:
    """One follower's place in the formation.

    Attributes:
        follower: The follower's name.
        refs: The robots it follows: one for ``l-psi``, two for ``l-l``.
        kind: ``"l-psi"`` or ``"l-l"``.
        desired: ``(l, psi)`` for ``l-psi``; ``(l_a, l_b)`` for ``l-l`` (m, rad).
    """

    follower: str
    refs: tuple[str, ...]
    kind: str
    desired: tuple[float, ...]

    def __post_init__(self) -> None:
        want = {"l-psi": 1, "l-l": 2}.get(self.kind)
        if want is None:
            raise ConfigurationError(
                f"followers.{self.follower}", f"unknown link kind {self.kind!r}"
            )
        if len(self.refs) != want or len(self.desired) != 2:
            raise ConfigurationError(
                f"followers.{self.follower}",
                f"an {self.kind} link follows {want} robot(s) with 2 desired values",
            )
        problems = ref_problems(self.follower, self.refs)
        if problems:
            raise ConfigurationError(f"followers.{self.follower}", problems[0])
        keys = ("l", "psi") if self.kind == "l-psi" else ("l[0]", "l[1]")
        for key, value in zip(keys, self.desired, strict=True):
            try:
                finite = bool(math.isfinite(value))
            except TypeError:
                finite = False
            if not finite:
                raise ConfigurationError(
                    f"followers.{self.follower}.{key}", f"must be a finite number, got {value!r}"
                )
        if self.kind == "l-psi" and not self.desired[0] > 0:
            raise ConfigurationError(f"followers.{self.follower}.l", "must be > 0 m")
        if self.kind == "l-l" and not min(self.desired) > 0:
            raise ConfigurationError(
                f"followers.{self.follower}.l", "both separations must be > 0 m"
            )

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the link's formation states, e.g. ``l_leader_a``, ``psi_leader_a``."""
        if self.kind == "l-psi":
            return (f"l_{self.refs[0]}_{self.follower}", f"psi_{self.refs[0]}_{self.follower}")
        return tuple(f"l_{r}_{self.follower}" for r in self.refs)

    @property
    def angle_states(self) -> tuple[bool, ...]:
        """Which of :attr:`state_names` are angles."""
        return (False, True) if self.kind == "l-psi" else (False, False)


@dataclass(frozen=True)
class FormationGraph:
    """The links of a formation, validated and ordered from the leader outwards.

    Raises:
        ConfigurationError: On a duplicate follower, an unknown followed robot, or a cycle;
            the message names the follower.
    """

    links: tuple[Link, ...]

    def __post_init__(self) -> None:
        names = [lk.follower for lk in self.links]
        if not names:
            raise ConfigurationError("followers", "a formation needs at least one follower")
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise ConfigurationError(f"followers.{n}", "duplicate follower name")
            seen.add(n)
        problems = graph_problems([(lk.follower, lk.refs) for lk in self.links])
        if problems:
            i, key, message = problems[0]
            where = f"followers.{names[i]}" + (".name" if key == "name" else "")
            raise ConfigurationError(where, message)

    def _topological(self) -> tuple[str, ...]:
        by_name = {lk.follower: lk for lk in self.links}
        placed: list[str] = []
        done = {LEADER}
        pending = [lk.follower for lk in self.links]
        while pending:
            ready = [n for n in pending if all(r in done for r in by_name[n].refs)]
            if not ready:
                raise ConfigurationError(
                    f"followers.{pending[0]}",
                    "the links form a cycle (" + " -> ".join(pending) + "); every follower "
                    "must lead back to the leader",
                )
            for n in ready:
                placed.append(n)
                done.add(n)
                pending.remove(n)
        return tuple(placed)

    @property
    def order(self) -> tuple[str, ...]:
        """Followers ordered so that each comes after the robots it follows.

        By depth from the leader (a follower one deeper than the deepest robot it
        follows), in the listed order within a depth.
        """
        return self._topological()

    @property
    def names(self) -> tuple[str, ...]:
        """Followers in the order the links were given."""
        return tuple(lk.follower for lk in self.links)

    def link(self, follower: str) -> Link:
        """The link of ``follower``."""
        for lk in self.links:
            if lk.follower == follower:
                return lk
        raise KeyError(follower)
