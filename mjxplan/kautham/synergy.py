"""Kautham synergy-tree files: the principal motion directions that guide its FOS planners.

A synergy-tree file (Kautham's `SynergyTree::load`, src/planner/omplg/synergy_tree.cpp) has two
top-level elements, so it is not one XML document; pugixml reads it as a fragment:

    <Position>                      # the zero-order synergy: where the demonstrations lie
      <Limits min= max=/> x n       #   per actuated DOF, to normalise positions to [0, 1]
      <ControlSet> <Offset><DOF value=/>..</Offset> <Control eigValue=><DOF value=/>..</Control>.. </ControlSet>
    </Position>
    <Velocity>                      # first-order synergies: how they move, cell by cell
      <Limits max=/> x n            #   per DOF, to normalise velocities
      <Tree><Root axis= location=><Left .../><Right .../></Root></Tree>   # a kd-tree; leaves: synergy=k
      <ControlSet>..</ControlSet> x K                                      # synergy k, in file order
    </Velocity>

A synergy is a box: offset b (its barycenter), half-sizes a (eigValues, decreasing, >= 0) along the
orthonormal axes U (each <Control>'s DOF values form one column). A configuration x (the actuated
DOF values, in Kautham's order: base translations, then joints) is normalised by the position
limits, expressed in the position synergy's frame, c_j = (x_n - b)·U_j / (2 a_j) + 0.5 (0.5 where
a_j = 0), and c walks the kd-tree (c[axis] < location: Left) down to its cell's velocity synergy.

    tree = read_synergy_tree(path)        # UserError (one line, naming the file) on a bad file
    tree.cell(x)                          # synergy index per configuration, -1 outside (x: [..., n])
    tree.field(x)                         # Kautham's vector field: the unit offset of x's synergy
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..formats.safe_xml import safe_parse_xml

_UNIT_TOL, _ORTHO_TOL = 1e-6, 2e-6  # Kautham's Synergy constructor checks


@dataclass(frozen=True)
class Synergy:
    """A box of motion: barycenter `offset` [n], half-sizes `eig` [n] (decreasing), unit axes as columns of `axes`."""

    offset: np.ndarray
    eig: np.ndarray
    axes: np.ndarray

    @property
    def dim(self) -> int:
        return len(self.offset)


@dataclass(frozen=True)
class SynergyTree:
    """A parsed synergy-tree file. The kd-tree is flat: node k is a leaf when `leaf[k] >= 0` (its synergy)."""

    source: str
    pos_limits: np.ndarray  # [n, 2] min, max per DOF
    position: Synergy  # zero-order synergy (offsets in [0, 1])
    vel_limits: np.ndarray  # [n] (> 0)
    synergies: tuple  # first-order Synergy per leaf index (offsets in [-1, 1])
    axis: np.ndarray  # [nodes] int
    location: np.ndarray  # [nodes] float
    left: np.ndarray  # [nodes] int (child node index; -1 at leaves)
    right: np.ndarray
    leaf: np.ndarray  # [nodes] synergy index, -1 for inner nodes

    @property
    def dim(self) -> int:
        return len(self.vel_limits)

    def cell_coords(self, x, clamp: bool = False):
        """(c [..., n] in the position synergy's unit frame, inside [...] bool) for configurations x [..., n]."""
        x = np.asarray(x, dtype=float)
        lo, hi = self.pos_limits[:, 0], self.pos_limits[:, 1]
        xn = (x - lo) / (hi - lo)
        z = self.position
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(z.eig > 0, (xn - z.offset) @ z.axes / (2.0 * z.eig) + 0.5, 0.5)
        inside = np.all((c >= 0) & (c <= 1), axis=-1)
        return (np.clip(c, 0.0, 1.0) if clamp else c), inside

    def cell(self, x, clamp: bool = False) -> np.ndarray:
        """Synergy index [...] of each configuration's cell; -1 where x leaves the position box and not `clamp`.

        Ties (c[axis] == location, a set of measure zero) go Right; Kautham flips a coin.
        """
        c, inside = self.cell_coords(x, clamp)
        flat = c.reshape(-1, self.dim)
        node = np.zeros(len(flat), dtype=np.int64)
        rows = np.arange(len(flat))
        for _ in range(len(self.leaf)):  # depth <= number of nodes
            inner = self.leaf[node] < 0
            if not inner.any():
                break
            go_left = flat[rows, self.axis[node]] < self.location[node]
            node = np.where(inner, np.where(go_left, self.left[node], self.right[node]), node)
        out = self.leaf[node].reshape(c.shape[:-1])
        return out if clamp else np.where(inside, out, -1)

    def field(self, x) -> np.ndarray:
        """Kautham's `SynergyTree::vectorField`: the unit offset of the cell's synergy (clamped lookup; 0 for b = 0)."""
        k = self.cell(x, clamp=True)
        b = np.stack([s.offset for s in self.synergies])[k]
        norm = np.linalg.norm(b, axis=-1, keepdims=True)
        return np.where(norm > np.finfo(float).eps, b / np.where(norm > 0, norm, 1.0), 0.0)


# -- reading -----------------------------------------------------------------------

def read_synergy_tree(path) -> SynergyTree:
    """Parse a Kautham synergy-tree file; one-line UserError naming the file (and line) when it is not one."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise UserError(f"synergy tree file not found: {src}")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise UserError(f"{src}: cannot read synergy tree file: {e.strerror or e}") from None
    # Two top-level elements: wrap them in one, in place of the declaration so line numbers stay right
    body, n = re.subn(rb"^\s*(\xef\xbb\xbf)?\s*<\?xml[^>]*\?>", b"", data, count=1)
    text = b"<SynergyTreeFile>" + (body if n else data) + b"</SynergyTreeFile>"
    try:
        root = safe_parse_xml(text=text, what="synergy tree")
    except UserError as e:
        raise UserError(str(e).replace("<string>", src, 1)) from None
    return _tree_from_xml(root, src)


def _fail(src: str, el, msg: str):
    line = f"line {el.sourceline}: " if el is not None and el.sourceline else ""
    raise UserError(f"{src}: {line}{msg}")


def _float(src: str, el, attr: str) -> float:
    raw = el.get(attr)
    if raw is None:
        _fail(src, el, f"<{el.tag}> needs a {attr}= attribute")
    try:
        v = float(raw)
    except ValueError:
        _fail(src, el, f"<{el.tag} {attr}={raw!r}> is not a number")
    if not np.isfinite(v):
        _fail(src, el, f"<{el.tag} {attr}={raw!r}> is not finite")
    return v


def _section(src: str, root, tag: str):
    el = root.find(tag)
    if el is None:
        _fail(src, None, f"synergy tree file has no <{tag}> section")
    return el


def _synergy(src: str, el, n: int, order: int) -> Synergy:
    """A <ControlSet> as a Synergy of n DOFs, with Kautham's checks (order 0: offsets in [0, 1]; 1: in [-1, 1])."""
    off_el = el.find("Offset")
    if off_el is None:
        _fail(src, el, "<ControlSet> needs an <Offset>")
    b = [_float(src, d, "value") for d in off_el.findall("DOF")]
    controls = el.findall("Control")
    if len(b) != n or len(controls) != n:
        _fail(src, el, f"<ControlSet> needs {n} offset DOFs and {n} <Control>s (one per DOF of the "
                       f"<Limits>), got {len(b)} and {len(controls)}")
    a, cols = [], []
    for c in controls:
        a.append(_float(src, c, "eigValue"))
        col = [_float(src, d, "value") for d in c.findall("DOF")]
        if len(col) != n:
            _fail(src, c, f"<Control> needs {n} <DOF value=> entries, got {len(col)}")
        cols.append(col)
    b, a, U = np.array(b), np.array(a), np.array(cols).T
    if np.any(a < 0):
        _fail(src, el, "<ControlSet>: eigValues can not be negative")
    if np.any(np.diff(a) > 0):
        _fail(src, el, "<ControlSet>: eigValues must be sorted in decreasing order")
    if np.any(np.abs(np.linalg.norm(U, axis=0) - 1) > _UNIT_TOL):
        _fail(src, el, "<ControlSet>: each <Control>'s DOF values must form a unit vector")
    gram = U.T @ U
    if np.any(np.abs(gram - np.diag(np.diag(gram))) > _ORTHO_TOL):
        _fail(src, el, "<ControlSet>: the <Control> vectors must be orthogonal")
    lo = 0.0 if order == 0 else -1.0
    if np.any(b < lo) or np.any(b > 1):
        _fail(src, el, f"<ControlSet>: offsets must be in [{lo:g}, 1]")
    return Synergy(b, a, U)


def _tree_from_xml(root, src: str) -> SynergyTree:
    pos, vel = _section(src, root, "Position"), _section(src, root, "Velocity")
    plims = pos.findall("Limits")
    n = len(plims)
    if n == 0:
        _fail(src, pos, "<Position> needs one <Limits min= max=/> per DOF")
    pl = np.array([[_float(src, e, "min"), _float(src, e, "max")] for e in plims])
    for e, (lo, hi) in zip(plims, pl):
        if not lo < hi:
            _fail(src, e, f"<Limits min={lo:g} max={hi:g}>: min must be below max")
    cs = pos.find("ControlSet")
    if cs is None:
        _fail(src, pos, "<Position> needs a <ControlSet> (the position synergy)")
    zos = _synergy(src, cs, n, 0)
    vlims = vel.findall("Limits")
    if len(vlims) != n:
        _fail(src, vel, f"<Velocity> needs {n} <Limits max=/> (one per DOF of <Position>), got {len(vlims)}")
    vl = np.array([_float(src, e, "max") for e in vlims])
    for e, v in zip(vlims, vl):
        if not v > 0:
            _fail(src, e, f"<Limits max={v:g}>: velocity limits must be positive")
    fos = tuple(_synergy(src, e, n, 1) for e in vel.findall("ControlSet"))
    tree_el = vel.find("Tree")
    top = tree_el.find("Root") if tree_el is not None else None
    if top is None:
        _fail(src, vel, "<Velocity> needs a <Tree><Root ...> (the cells' kd-tree)")
    axis, loc, left, right, leaf = [], [], [], [], []

    def node(el) -> int:
        k = len(leaf)
        axis.append(0), loc.append(0.0), left.append(-1), right.append(-1), leaf.append(-1)
        if el.get("synergy") is not None:
            raw = el.get("synergy")
            if not raw.strip().isdigit() or int(raw) >= len(fos):
                _fail(src, el, f"<{el.tag} synergy={raw!r}>: no such velocity synergy (the file has {len(fos)} "
                               "<ControlSet>s, numbered from 0)")
            leaf[k] = int(raw)
            return k
        raw = el.get("axis")
        if raw is None or not raw.strip().isdigit() or int(raw) >= n:
            _fail(src, el, f"<{el.tag}> needs axis= (a DOF index below {n}) or synergy=")
        axis[k], loc[k] = int(raw), _float(src, el, "location")
        kids = el.find("Left"), el.find("Right")
        if kids[0] is None or kids[1] is None:
            _fail(src, el, f"<{el.tag}>: an inner node needs both <Left> and <Right>")
        left[k] = node(kids[0])
        right[k] = node(kids[1])
        return k

    node(top)
    return SynergyTree(src, pl, zos, vl, fos, np.array(axis), np.array(loc), np.array(left), np.array(right),
                       np.array(leaf))


__all__ = ["Synergy", "SynergyTree", "read_synergy_tree"]
