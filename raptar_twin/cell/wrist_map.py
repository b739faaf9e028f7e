"""Verdicts of the wrist-and-tool pairs over (q6, q7), filled in as checks reach them.

Every checked pair among link5, link6, link7 and the tool has a relative pose that depends on q6
and q7 alone: link6 turns on joint 6 in link5, link7 on joint 7 in link6, and the tool is welded
to link7. These pairs decide most collisions over the whole joint range (the tool folded into the
wrist), and near home they are always within each other's bounding spheres (the bracket over the
joint-7 housing), so MuJoCo runs their narrow phase at every check. A map over cells of
(q6, q7) says per cell that every one of them keeps beyond its threshold everywhere in the cell
(``FREE``), that one of them is within its threshold everywhere in the cell (``BLOCKED``), or
neither (``UNSURE``: the checker then checks them itself, as without a map).

Why a verdict holds everywhere in its cell (the argument of conservative advancement): no point
of a pair's distal geom moves, relative to the proximal one, farther than
``|dq6| L6 + |dq7| L7`` (``L_k``: an upper bound of its distance from joint k's axis; joint 6
counts only for pairs with link5), so the pair's signed distance anywhere in a cell is its
distance at the centre within that bound over the cell's half-widths. ``WRIST_MAP_EPS_M`` more on
either side absorbs the narrow phase's own tolerance.

Two grids: tool vs link6 over q7 alone, in cells fine enough to certify the bracket's 0.75 mm
over the joint-7 housing (which it keeps at every q7), and link5 vs link7 and the tool over
(q6, q7). Each is filled one coarse cell (``2**WRIST_MAP_LEVELS`` finest cells wide) at a time,
when a check first lands in it: the cell is classified at its centre and split in four while
undecided, down to the finest cells. A scan near home fills a few coarse cells; uniform samples of
the whole range fill all of them once (1.2-2.4 s on the 2-core machine).
"""

from __future__ import annotations

import copy
import math
import threading
import weakref

import mujoco
import numpy as np

from raptar_twin.cell.levers import geom_levers

FREE, BLOCKED, UNSURE = 0, 1, 2
_UNFILLED = 3
WRIST_MAP_Q7_CELL_RAD = math.radians(0.05)  # tool vs link6 (0.15 mm of bracket travel)
WRIST_MAP_CELL_RAD = math.radians(0.5)  # link5's pairs, both joints
WRIST_MAP_LEVELS = 4
WRIST_MAP_EPS_M = 1e-4
# Pairs are reported up to this distance (beyond it a pair's slack is taken as this minus its
# threshold, which certifies all but the coarsest cells).
WRIST_MAP_REPORT_M = 0.05
Q6, Q7 = 5, 6  # joint indices
_ANY_Q6 = 1e3  # the q7-only grid: one row wide enough for every q6
_array_min = np.minimum.reduce  # ndarray.min's Python wrapper costs more than the reduction


class Grid:
    """Cell verdicts over (q6, q7), row-major, each coarse cell filled on first use; outside the
    grid: ``UNSURE``."""

    def __init__(self, classifier: _Classifier, q6_lo_rad: float, q7_lo_rad: float,
                 cell6_rad: float, cell7_rad: float, coarse6: int, coarse7: int,
                 split6: bool) -> None:
        self.q6_lo_rad, self.q7_lo_rad = q6_lo_rad, q7_lo_rad
        self.cell6_rad, self.cell7_rad = cell6_rad, cell7_rad
        top = 2 ** WRIST_MAP_LEVELS
        self._top6 = top if split6 else 1
        self._top7 = top
        self.n6, self.n7 = coarse6 * self._top6, coarse7 * top
        self.codes = bytearray([_UNFILLED]) * (self.n6 * self.n7)
        self._classifier = classifier
        # Checkers in several threads may share a map; its classifier has one MjData.
        self._fill_lock = threading.Lock()

    def verdict_at(self, q6_rad: float, q7_rad: float) -> int:
        x = (q6_rad - self.q6_lo_rad) / self.cell6_rad
        y = (q7_rad - self.q7_lo_rad) / self.cell7_rad
        if not (0.0 <= x < self.n6 and 0.0 <= y < self.n7):
            return UNSURE
        i, j = int(x), int(y)
        code = self.codes[i * self.n7 + j]
        if code == _UNFILLED:
            self._fill(i - i % self._top6, j - j % self._top7)
            code = self.codes[i * self.n7 + j]
        return code

    def box_free(self, i0: int, i1: int, j0: int, j1: int) -> bool:
        """Every cell of rows i0..i1 and columns j0..j1 (inclusive, inside the grid) is FREE;
        unfilled coarse cells among them are filled first."""
        n7, top6, top7 = self.n7, self._top6, self._top7
        for i in range(i0 - i0 % top6, i1 + 1, top6):
            for j in range(j0 - j0 % top7, j1 + 1, top7):
                if self.codes[i * n7 + j] == _UNFILLED:
                    self._fill(i, j)
        codes = self.codes
        return all(max(codes[r * n7 + j0:r * n7 + j1 + 1]) == FREE for r in range(i0, i1 + 1))

    def filled_fraction(self) -> float:
        return 1.0 - self.codes.count(_UNFILLED) / len(self.codes)

    def fill_all(self) -> None:
        for i in range(0, self.n6, self._top6):
            for j in range(0, self.n7, self._top7):
                if self.codes[i * self.n7 + j] == _UNFILLED:
                    self._fill(i, j)

    def fraction(self, code: int) -> float:
        """Share of the filled cells with this verdict."""
        filled = len(self.codes) - self.codes.count(_UNFILLED)
        return self.codes.count(code) / filled if filled else 0.0

    def _fill(self, i0: int, j0: int) -> None:
        with self._fill_lock:
            if self.codes[i0 * self.n7 + j0] == _UNFILLED:  # not filled by another thread
                self._refine(i0, j0)

    def _refine(self, i0: int, j0: int) -> None:
        cells, size6, size7 = [(i0, j0)], self._top6, self._top7
        classify = self._classifier.classify
        while cells:
            h6, h7 = size6 * self.cell6_rad / 2.0, size7 * self.cell7_rad / 2.0
            split = []
            for i, j in cells:
                verdict = classify(self.q6_lo_rad + i * self.cell6_rad + h6,
                                   self.q7_lo_rad + j * self.cell7_rad + h7, h6, h7)
                if verdict == UNSURE and size7 > 1:
                    t6 = max(size6 // 2, 1)
                    t7 = size7 // 2
                    split += [(i + a, j + b) for a in range(0, size6, t6)
                              for b in range(0, size7, t7)]
                    continue
                row = bytes([verdict]) * size7
                for r in range(i, i + size6):
                    self.codes[r * self.n7 + j:r * self.n7 + j + size7] = row
            size6, size7 = max(size6 // 2, 1), size7 // 2
            cells = split


class WristMap:
    """Tool vs link6 over q7, and link5 vs link7 and the tool over (q6, q7)."""

    def __init__(self, tool_link6: Grid, link5: Grid,
                 body_pairs: tuple[tuple[str, str], ...]) -> None:
        self.tool_link6, self.link5 = tool_link6, link5
        self.body_pairs = body_pairs  # what it decides, as body-name pairs
        if tool_link6.q7_lo_rad != link5.q7_lo_rad:
            raise ValueError("the wrist grids must start at the same q7")
        # Both grids index q7 from the same start: a fine (tool vs link6) column j lies in
        # link5's column j // ratio7; configurations past either grid's end are UNSURE.
        self._ratio7 = round(link5.cell7_rad / tool_link6.cell7_rad)
        self._n7 = min(tool_link6.n7, link5.n7 * self._ratio7)
        self.verdict = self._verdict_function()

    def _verdict_function(self):
        """``verdict(q_rad) -> FREE / BLOCKED / UNSURE`` (only q6 and q7 matter). The checker's
        inner loop: one call reads both grids, with every constant a local of the closure."""
        a_grid, b_grid = self.tool_link6, self.link5
        a_codes, b_codes = a_grid.codes, b_grid.codes
        lo6, lo7 = b_grid.q6_lo_rad, b_grid.q7_lo_rad
        inv6, inv7 = 1.0 / b_grid.cell6_rad, 1.0 / a_grid.cell7_rad
        ratio7, n6, n7, b_n7 = self._ratio7, b_grid.n6, self._n7, b_grid.n7

        def verdict(q_rad) -> int:
            try:
                q6, q7 = q_rad.item(5), q_rad.item(6)
            except AttributeError:  # a sequence, not an array
                q6, q7 = float(q_rad[5]), float(q_rad[6])
            x = (q6 - lo6) * inv6
            y = (q7 - lo7) * inv7
            if not (0.0 <= x < n6 and 0.0 <= y < n7):
                return UNSURE
            j = int(y)
            a = a_codes[j]
            if a == _UNFILLED:
                a = a_grid.verdict_at(0.0, q7)
            if a == BLOCKED:
                return BLOCKED
            b = b_codes[int(x) * b_n7 + j // ratio7]
            if b == _UNFILLED:
                b = b_grid.verdict_at(q6, q7)
            return b if b == BLOCKED else max(a, b)

        return verdict

    def span_free(self, q_a, q_b) -> bool:
        """Every configuration of the straight edge q_a -> q_b keeps the wrist's pairs beyond
        their thresholds: the cells of the box its (q6, q7) span covers are all FREE."""
        a, b = self.tool_link6, self.link5
        x0, x1 = sorted(((float(q[Q6]) - b.q6_lo_rad) / b.cell6_rad for q in (q_a, q_b)))
        y0, y1 = sorted(((float(q[Q7]) - a.q7_lo_rad) / a.cell7_rad for q in (q_a, q_b)))
        if not (0.0 <= x0 and x1 < b.n6 and 0.0 <= y0 and y1 < self._n7):
            return False
        j0, j1 = int(y0), int(y1)
        return (a.box_free(0, 0, j0, j1)
                and b.box_free(int(x0), int(x1), j0 // self._ratio7, j1 // self._ratio7))

    def fill_all(self) -> None:
        self.tool_link6.fill_all()
        self.link5.fill_all()


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def wrist_map(checker) -> WristMap | None:
    """The map for a checker's scene and pair thresholds (one per scene and thresholds, shared
    by its checkers), None when the checker allows extra pairs (the map would not know them) or
    the arm carries no tool."""
    if checker._extra_allowed or not checker._tool.any():
        return None
    pairs = wrist_pairs(checker)
    thr = checker._threshold
    key = tuple((a, b, float(thr[a, b])) for a, b in pairs)
    per_scene = _CACHE.setdefault(checker.scene, {})
    if key not in per_scene:
        per_scene[key] = _new_map(checker, pairs)
    return per_scene[key]


def wrist_pairs(checker) -> list[tuple[int, int]]:
    """The checker's geom pairs among link5, link6, link7 and the tool."""
    group = checker._tool | np.array([n.startswith(("panda/link5", "panda/link6", "panda/link7"))
                                      for n in checker.geom_names])
    return [(a, b) for a, b in checker.pairs if group[a] and group[b]]


def _body_pairs(m: mujoco.MjModel, pairs) -> tuple[tuple[str, str], ...]:
    return tuple(sorted({tuple(sorted((_body_name(m, a), _body_name(m, b)))) for a, b in pairs}))


def _body_name(m: mujoco.MjModel, geom: int) -> str:
    return m.body(int(m.geom_bodyid[geom])).name


def _new_map(checker, pairs: list[tuple[int, int]]) -> WristMap:
    lever, chain_len = geom_levers(checker.model, checker.scene.joint_ids)
    lo, hi = checker.scene.q_min_rad, checker.scene.q_max_rad
    link6 = checker._link6
    top = 2 ** WRIST_MAP_LEVELS

    def coarse(joint: int, cell_rad: float) -> int:
        return math.ceil((hi[joint] - lo[joint]) / (cell_rad * top))

    tool_link6 = Grid(_Classifier(checker, [p for p in pairs if link6[p[0]] or link6[p[1]]],
                                  lever, chain_len),
                      -_ANY_Q6 / 2.0, float(lo[Q7]), _ANY_Q6, WRIST_MAP_Q7_CELL_RAD,
                      1, coarse(Q7, WRIST_MAP_Q7_CELL_RAD), split6=False)
    link5 = Grid(_Classifier(checker, [p for p in pairs if not (link6[p[0]] or link6[p[1]])],
                             lever, chain_len),
                 float(lo[Q6]), float(lo[Q7]), WRIST_MAP_CELL_RAD, WRIST_MAP_CELL_RAD,
                 coarse(Q6, WRIST_MAP_CELL_RAD), coarse(Q7, WRIST_MAP_CELL_RAD), split6=True)
    return WristMap(tool_link6, link5, _body_pairs(checker.model, pairs))


class _Classifier:
    """A cell's verdict for a set of pairs from their distances at its centre (module doc), on
    a model copy where only those pairs' geoms collide, with margins that report them up to
    ``WRIST_MAP_REPORT_M``."""

    def __init__(self, checker, pairs, lever, chain_len) -> None:
        m = copy.copy(checker.model)
        keep = np.zeros(m.ngeom, dtype=bool)
        keep[[g for pair in pairs for g in pair]] = True
        # Clearing geoms' bits only removes pairs: the compiled per-body bits the broad phase
        # filters by first stay a superset of what the kept geoms need.
        m.geom_contype[~keep] = 0
        m.geom_conaffinity[~keep] = 0
        m.geom_margin[:] = 0.0
        m.geom_margin[keep] = WRIST_MAP_REPORT_M / 2.0  # a pair is reported within the sum
        self.m, self.d = m, mujoco.MjData(m)
        n = m.ngeom
        # Per pair (flat index a * ngeom + b): its threshold (other pairs -inf: infinite slack)
        # and how far it may close per rad of q6 and of q7.
        self.thr = np.full(n * n, -np.inf)
        self.rate = np.zeros((n * n, 2))
        for a, b in pairs:
            near, far = (a, b) if chain_len[a] <= chain_len[b] else (b, a)
            rate6 = lever[far, Q6] if chain_len[near] <= Q6 else 0.0
            for flat in (a * n + b, b * n + a):
                self.thr[flat] = checker._threshold[a, b]
                self.rate[flat] = (rate6, lever[far, Q7])
        self.max_thr = max(float(checker._threshold[a, b]) for a, b in pairs)
        self.max_rate = self.rate.max(axis=0)
        self.stride = np.array([n, 1])
        self.d.qpos[checker._qadr] = np.clip(0.0, checker.scene.q_min_rad,
                                             checker.scene.q_max_rad)
        self.adr6, self.adr7 = (int(a) for a in checker._qadr[[Q6, Q7]])
        self._bound = {}  # per cell size: each pair's motion bound

    def classify(self, q6: float, q7: float, half6: float, half7: float) -> int:
        m, d = self.m, self.d
        qpos = d.qpos
        qpos[self.adr6], qpos[self.adr7] = q6, q7
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        key = (half6, half7)
        if key not in self._bound:
            self._bound[key] = (self.rate @ np.array(key), float(self.max_rate @ np.array(key)))
        bound, max_bound = self._bound[key]
        lower = WRIST_MAP_REPORT_M - self.max_thr - max_bound  # the unreported pairs
        n = d.ncon
        if n:
            contact = d.contact
            flat = contact.geom[:n] @ self.stride
            slack = contact.dist[:n] - self.thr[flat]  # +inf for pairs not decided here
            b = bound[flat]
            if float(_array_min(slack + b)) < -WRIST_MAP_EPS_M:
                return BLOCKED
            lower = min(lower, float(_array_min(slack - b)))
        return FREE if lower > WRIST_MAP_EPS_M else UNSURE
