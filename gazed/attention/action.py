"""Where to look while someone speaks (pure): the pose that maximises the expected time on
the speaker, from the belief over who speaks (`gazed.attention.belief`).

The candidates are head poses:

- each person's (`look`): on them at once if they speak;
- poses that bring several people into one picture (`group`): the nearest to the
  head of the yaws that show them all, kept within `NEAR_PERSON_DEG` of one of
  them (never a look at nobody while the map holds people);
- the pose the head holds (`stay`);
- the voice's direction when nobody known is there (`voice`), or, with no
  direction, a direction not looked at lately (`explore`): only when the map
  cannot explain the voice (`OTHER` is the likeliest), only within the room's
  extent.

The value of a pose is the expected time on the speaker over the next `horizon_s`:
for each person, P(they speak) times the time left once the head is there (a move
takes `move_time`) if the pose is on them, or, if the pose only shows them, the
time left after their face has been scored there (`evidence_s`) and a second move.
The pose with the highest value wins; the current target gets `stick_s` (a move must
be worth more than the fraction of a second it may be wrong by).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from gazed.attention.belief import OTHER

MOVE_BASE_S = 0.3          # a move's duration: this, plus ...
MOVE_DPS = 120.0           # ... the amplitude at this speed (the VAE's moves: 0.45 s for 20 deg, 0.9 for 70)
ON_DEG = 6.0               # the head this near a person's direction is on them (the report's 10, with a margin)
EDGE_DEG = 3.0             # in the picture: this far inside its edge, and half a face
NEAR_PERSON_DEG = 18.0     # a group pose stays this near one of its people
EXPLORE_DISCOUNT = 0.8     # a look for someone unknown finds them this often


def move_time(amplitude_deg: float) -> float:
    """How long a move of this many degrees takes (0 for none)."""
    a = abs(amplitude_deg)
    return 0.0 if a < ON_DEG else MOVE_BASE_S + a / MOVE_DPS


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class Place:
    """A person of the map, as the choice needs them."""

    id: int
    yaw: float
    pitch: float
    half_yaw: float = 5.0


@dataclass
class Option:
    kind: str                          # "look", "group", "stay", "voice", "explore"
    yaw: float
    pitch: float
    person: int | None = None          # the person looked at ("look"), or the nearest ("group")
    shows: tuple[int, ...] = ()        # the people in the picture there
    value: float = 0.0                 # expected seconds on the speaker within the horizon
    move_s: float = 0.0
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class ActionModel:
    hfov_deg: float = 90.0
    horizon_s: float = 3.0
    evidence_s: float = 1.0            # after a move, until the faces there are scored on still frames
    stick_s: float = 0.35
    extent_deg: float = 100.0          # the room: where people can be (and the joints reach)

    def reach(self, p: Place) -> float:
        """How far the head may point from `p` with their face still in the picture."""
        return self.hfov_deg / 2.0 - EDGE_DEG - p.half_yaw

    def visible(self, p: Place, yaw: float) -> bool:
        return abs(_wrap(p.yaw - yaw)) <= self.reach(p)

    def on(self, p: Place, yaw: float) -> bool:
        return abs(_wrap(p.yaw - yaw)) <= max(ON_DEG, 0.6 * p.half_yaw)

    def value(self, o: Option, belief: Mapping[int, float], people: Sequence[Place]) -> float:
        """Expected seconds on the speaker within the horizon, were the head to go to `o`
        (its `move_s` set: the time the move there takes)."""
        t_move = o.move_s
        total = 0.0
        for p in people:
            b = belief.get(p.id, 0.0)
            if self.on(p, o.yaw):
                total += b * max(0.0, self.horizon_s - t_move)
            elif self.visible(p, o.yaw):
                later = t_move + self.evidence_s + move_time(_wrap(p.yaw - o.yaw))
                total += b * max(0.0, self.horizon_s - later)
        if o.kind == "voice":               # toward the voice's direction: on them, if it is right
            total += belief.get(OTHER, 0.0) * max(0.0, self.horizon_s - t_move)
        elif o.kind == "explore":           # somewhere nobody has been seen: someone there, perhaps
            later = t_move + 0.5 * self.evidence_s
            total += EXPLORE_DISCOUNT * belief.get(OTHER, 0.0) * max(0.0, self.horizon_s - later)
        return total

    def options(self, people: Sequence[Place], head: tuple[float, float], explore: Sequence[float] = (),
                pitch: float = 0.0, toward_voice: bool = False) -> list[Option]:
        """Every candidate pose (module doc)."""
        out = [Option("stay", head[0], head[1])]
        for p in people:
            out.append(Option("look", p.yaw, p.pitch, person=p.id))
        for group in _groups(people):
            lo = max(p.yaw - self.reach(p) for p in group)
            hi = min(p.yaw + self.reach(p) for p in group)
            if lo > hi:
                continue
            # nearest the head, inside [lo, hi], within NEAR_PERSON_DEG of one of the group
            spots = []
            for p in group:
                a, b = max(lo, p.yaw - NEAR_PERSON_DEG), min(hi, p.yaw + NEAR_PERSON_DEG)
                if a <= b:
                    spots.append(min(max(head[0], a), b))
            if not spots:
                continue
            yaw = min(spots, key=lambda y: abs(y - head[0]))
            nearest = min(group, key=lambda p: abs(p.yaw - yaw))
            out.append(Option("group", yaw, sum(p.pitch for p in group) / len(group), person=nearest.id,
                              shows=tuple(p.id for p in group)))
        lim = self.extent_deg
        for y in explore:
            if abs(y) <= lim:
                out.append(Option("voice" if toward_voice else "explore", y, pitch))
        for o in out:
            o.shows = tuple(p.id for p in people if self.visible(p, o.yaw))
        return out

    def best(self, belief: Mapping[int, float], people: Sequence[Place], head: tuple[float, float], *,
             current: tuple[float, float] | None = None, explore: Sequence[float] = (), pitch: float = 0.0,
             toward_voice: bool = False) -> tuple[Option, list[Option]]:
        """The option of highest value (the current target's gets `stick_s`), and all of them;
        `explore`: directions to look in for someone unknown (`toward_voice`: the voice's own)."""
        opts = self.options(people, head, explore, pitch, toward_voice)
        for o in opts:
            o.move_s = move_time(_wrap(o.yaw - head[0]))
            o.value = self.value(o, belief, people)
            if current is not None and abs(_wrap(o.yaw - current[0])) < ON_DEG:
                o.value += self.stick_s
        return max(opts, key=lambda o: (o.value, -o.move_s)), opts


def _groups(people: Sequence[Place]) -> list[list[Place]]:
    """Runs of neighbours by yaw (two or more): the sets one picture might show."""
    ps = sorted(people, key=lambda p: p.yaw)
    out = []
    for i in range(len(ps)):
        for j in range(i + 2, len(ps) + 1):
            out.append(ps[i:j])
    return out if len(ps) <= 8 else [g for g in out if len(g) <= 3]


def explained(belief: Mapping[int, float]) -> bool:
    """The map explains the voice: someone it holds is likelier than a stranger."""
    other = belief.get(OTHER, 0.0)
    return any(v > other for k, v in belief.items() if k != OTHER)

