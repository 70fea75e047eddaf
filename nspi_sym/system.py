"""Control-affine systems ẋ = f(x) + G(x)u declared with CasADi SX symbols.

A system knows its state ``x`` (n_x), input ``u`` (n_u), drift ``f(x)`` (n_x) and input
matrix ``G(x)`` (n_x × n_u), the configuration ``q`` (a subset of the states, the paper's q),
named groups of states (``"position"``, ``"heading"``...) and, for a multi-agent system, which
slice of x and u belongs to which agent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import ModelError
from .params import Parameter, ParameterSet


@dataclass(frozen=True)
class Agent:
    """Agent ``name`` owns states ``x[state]`` and inputs ``u[input]`` of a composed system."""

    name: str
    state: slice
    input: slice


def size_of(name: str) -> property:
    """A read-only property: the number of entries of the SX attribute ``name``, an int."""
    return property(lambda self: int(getattr(self, name).numel()), doc=f"Number of entries of ``{name}``.")


def _as_sx(value, what: str) -> ca.SX:
    if isinstance(value, ca.MX):
        raise ModelError(f"{what} is an MX expression; declare the system with casadi.SX symbols")
    try:
        return ca.SX(value)
    except Exception as exc:  # casadi raises NotImplementedError/RuntimeError for odd inputs
        raise ModelError(f"{what} must be a CasADi SX expression or numbers, got {type(value).__name__}") from exc


def _check_symbols(vec, what: str) -> ca.SX:
    if not isinstance(vec, ca.SX):
        raise ModelError(
            f"{what} must be a column of casadi.SX symbols (e.g. casadi.SX.sym('{what}', n)), got {type(vec).__name__}"
        )
    if vec.size2() != 1 and vec.size1() == 1:
        vec = vec.T
    if vec.size2() != 1:
        raise ModelError(f"{what} must be a column vector, got shape {vec.shape}")
    if vec.numel() == 0:
        raise ModelError(f"{what} is empty; a system needs at least one {what}")
    for i in range(vec.numel()):
        if not vec[i].is_symbolic():
            raise ModelError(f"{what}[{i}] = {vec[i]} is an expression, not a symbol; use plain SX.sym symbols")
    hashes = [vec[i].element_hash() for i in range(vec.numel())]
    if len(set(hashes)) != len(hashes):
        seen: dict[int, int] = {}
        for i, h in enumerate(hashes):
            if h in seen:
                raise ModelError(
                    f"{what}[{seen[h]}] and {what}[{i}] are the same symbol {vec[i]}; each must be distinct"
                )
            seen[h] = i
    return vec


def _hashes(vec: ca.SX) -> list[int]:
    return [vec[i].element_hash() for i in range(vec.numel())]


class ControlAffineSystem:
    """ẋ = f(x) + G(x) u with x ∈ R^{n_x}, u ∈ R^{n_u}.

    Parameters
    ----------
    x, u : SX column vectors of distinct symbols (state, input).
    f : SX (n_x × 1), the drift, a function of x (and declared parameters) only.
    G : SX (n_x × n_u), the input matrix, a function of x (and parameters) only.
    q : SX symbols, a subset of ``x``: the configuration (default: all of x).
    name : a label used in messages and generated code.
    params : parameters that ``f`` or ``G`` may use (a :class:`ParameterSet` or list).
    groups : named index lists into x, e.g. ``{"position": [0, 1]}``.
    agents : for composed systems, the agents' slices (see :func:`compose`).

    Models may attach facts that tasks need: ``link_lengths`` (m) on a planar arm
    (:func:`nspi_sym.models.planar_arm`), ``None`` elsewhere.
    """

    link_lengths: list[float] | None = None

    def __init__(
        self,
        x,
        u,
        f,
        G,
        q=None,
        name: str = "system",
        params: Sequence[Parameter] | ParameterSet = (),
        groups: Mapping[str, Sequence[int]] | None = None,
        agents: Sequence[Agent] | None = None,
    ):
        if not isinstance(name, str) or not name.isidentifier():
            raise ModelError(f"name={name!r} must be an identifier (letters, digits, underscores)")
        self.name = name
        self.x = _check_symbols(x, "x")
        self.u = _check_symbols(u, "u")
        clash = set(_hashes(self.x)) & set(_hashes(self.u))
        if clash:
            shared = [str(self.u[i]) for i, h in enumerate(_hashes(self.u)) if h in clash]
            raise ModelError(f"x and u share the symbol(s) {shared}; states and inputs must be distinct symbols")
        self.params = params if isinstance(params, ParameterSet) else ParameterSet(params)
        nx, nu = self.nx, self.nu
        f = _as_sx(f, "f")
        if f.shape == (1, nx) and nx > 1:
            f = f.T
        if f.shape != (nx, 1):
            raise ModelError(f"f has shape {f.shape}; it must be ({nx}, 1), one entry per state")
        G = _as_sx(G, "G")
        if G.shape != (nx, nu):
            raise ModelError(f"G has shape {G.shape}; it must be ({nx}, {nu}) = (n_x, n_u)")
        for expr, what in ((f, "f"), (G, "G")):
            if ca.depends_on(expr, self.u):
                used = [str(self.u[i]) for i in range(nu) if ca.depends_on(expr, self.u[i])]
                raise ModelError(
                    f"{what} depends on the input(s) {used}; a control-affine system needs f(x) and G(x) free of u"
                )
        allowed = set(_hashes(self.x)) | {s.element_hash() for s in self.params.symbols()}
        for expr, what in ((f, "f"), (G, "G")):
            free = [s for s in ca.symvar(expr) if s.element_hash() not in allowed]
            if free:
                raise ModelError(
                    f"{what} uses symbol(s) {[str(s) for s in free]} that are neither states nor declared "
                    f"parameters; add them to x or declare them with params=[nspi_sym.parameter(...)]"
                )
        self.f = f
        self.G = G
        if q is None:
            self.q = self.x
            self.q_index = list(range(nx))
        else:
            q = _check_symbols(q, "q")
            index = {h: i for i, h in enumerate(_hashes(self.x))}
            missing = [str(q[i]) for i, h in enumerate(_hashes(q)) if h not in index]
            if missing:
                raise ModelError(f"q contains {missing}, which are not states; q must be a subset of x")
            self.q = q
            self.q_index = [index[h] for h in _hashes(q)]
        self.groups = {k: [int(i) for i in v] for k, v in (groups or {}).items()}
        for gname, idx in self.groups.items():
            if any(i < 0 or i >= nx for i in idx):
                raise ModelError(f"group {gname!r} has indices {idx} outside 0..{nx - 1}")
        self.agents = list(agents) if agents else [Agent(name, slice(0, nx), slice(0, nu))]

    # ------------------------------------------------------------------ sizes
    nx = size_of("x")
    nu = size_of("u")
    nq = size_of("q")

    # ------------------------------------------------------------------ access
    @property
    def xdot(self) -> ca.SX:
        """The right-hand side f(x) + G(x)u as an SX expression of x and u."""
        return self.f + ca.mtimes(self.G, self.u)

    def agent(self, name_or_index) -> Agent:
        """The agent called ``name`` (or at position ``index``, 0-based)."""
        if isinstance(name_or_index, (int, np.integer)):
            if not 0 <= name_or_index < len(self.agents):
                raise ModelError(
                    f"agent index {name_or_index} out of range; the system has {len(self.agents)} agent(s)"
                )
            return self.agents[int(name_or_index)]
        for ag in self.agents:
            if ag.name == name_or_index:
                return ag
        raise ModelError(f"no agent {name_or_index!r}; agents are {[a.name for a in self.agents]}")

    def group_key(self, group: str, agent=None) -> str:
        """Name of ``group`` of ``agent`` in ``groups``: "agent2.position" in a composed system
        (also one composed of a single agent), plain "position" in a model's own system."""
        if agent is None:
            return group
        prefixed = f"{self.agent(agent).name}.{group}"
        return prefixed if prefixed in self.groups or len(self.agents) > 1 else group

    def select(self, group: str, agent=None) -> ca.SX:
        """States of ``group`` (e.g. "position"), of one ``agent`` of a composed system if given."""
        key = self.group_key(group, agent)
        if key not in self.groups:
            raise ModelError(f"system {self.name!r} has no state group {key!r}; groups are {sorted(self.groups)}")
        return ca.vertcat(*(self.x[i] for i in self.groups[key]))

    def group_index(self, group: str, agent=None) -> list[int]:
        key = self.group_key(group, agent)
        if key not in self.groups:
            raise ModelError(f"system {self.name!r} has no state group {key!r}; groups are {sorted(self.groups)}")
        return list(self.groups[key])

    def dynamics_function(self) -> ca.Function:
        """casadi.Function ``xdot(x, u, p)``."""
        return ca.Function(
            f"{self.name}_xdot", [self.x, self.u, self.params.symbol], [self.xdot], ["x", "u", "p"], ["xdot"]
        )

    def check_state(self, x0, what: str = "x0") -> np.ndarray:
        """Return ``x0`` as a float vector of length n_x, or raise a clear error."""
        try:
            arr = np.asarray(x0, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"{what}={x0!r} must be {self.nx} numbers, one per state {self.state_names}") from None
        if arr.ndim > 1 and arr.shape not in ((self.nx, 1), (1, self.nx)):
            raise ModelError(
                f"{what} has shape {arr.shape}; give a vector of n_x = {self.nx} states {self.state_names} "
                f"(one state, not a trajectory or a matrix)"
            )
        arr = arr.ravel()
        if arr.size != self.nx:
            raise ModelError(
                f"{what} has {arr.size} entries; system {self.name!r} has n_x = {self.nx} states {self.state_names}"
            )
        if not np.all(np.isfinite(arr)):
            bad = [self.state_names[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise ModelError(f"{what} is not finite in {bad}: {arr.tolist()}")
        return arr

    @property
    def state_names(self) -> list[str]:
        return [str(self.x[i]) for i in range(self.nx)]

    @property
    def input_names(self) -> list[str]:
        return [str(self.u[i]) for i in range(self.nu)]

    def actuated_rows(self) -> list[int]:
        """Rows of G that are not identically zero: the states driven directly by u (and noise)."""
        rows = []
        for i in range(self.nx):
            if any(not self.G[i, j].is_zero() for j in range(self.nu)):
                rows.append(i)
        return rows

    def __repr__(self) -> str:
        return (
            f"ControlAffineSystem({self.name!r}, n_x={self.nx}, n_u={self.nu}, agents={[a.name for a in self.agents]})"
        )


def compose(
    systems: Sequence[ControlAffineSystem], names: Sequence[str] | None = None, name: str = "team"
) -> ControlAffineSystem:
    """Stack agents into one system: x = [x⁽¹⁾; x⁽²⁾; ...], u = [u⁽¹⁾; ...], block-diagonal G.

    Each agent's symbols are created anew (``names[i]`` prefix), so the same model can be
    used for every agent. Group ``g`` of agent ``a`` becomes group ``"a.g"``.
    """
    systems = list(systems)
    if not systems:
        raise ModelError("compose() needs at least one system")
    names = list(names) if names is not None else [f"agent{i + 1}" for i in range(len(systems))]
    if len(names) != len(systems):
        raise ModelError(f"compose(): {len(systems)} systems but {len(names)} names")
    if len(set(names)) != len(names):
        raise ModelError(f"compose(): agent names must be unique, got {names}")
    xs: list[ca.SX] = []
    us: list[ca.SX] = []
    fs: list[ca.SX] = []
    Gs: list[ca.SX] = []
    qs: list[ca.SX] = []
    agents: list[Agent] = []
    groups: dict[str, list[int]] = {}
    params = ParameterSet()
    x0 = u0 = 0
    for sysm, aname in zip(systems, names):
        if not aname.isidentifier():
            raise ModelError(f"agent name {aname!r} must be an identifier")
        xn = ca.vertcat(*(ca.SX.sym(f"{aname}_{sysm.state_names[i]}") for i in range(sysm.nx)))
        un = ca.vertcat(*(ca.SX.sym(f"{aname}_{sysm.input_names[i]}") for i in range(sysm.nu)))
        sub = ca.substitute([sysm.f, sysm.G], [sysm.x, sysm.u], [xn, un])
        xs.append(xn)
        us.append(un)
        fs.append(sub[0])
        Gs.append(sub[1])
        qs.extend(xn[i] for i in sysm.q_index)
        params.merge(sysm.params)
        for gname, idx in sysm.groups.items():
            groups[f"{aname}.{gname}"] = [x0 + i for i in idx]
        agents.append(Agent(aname, slice(x0, x0 + sysm.nx), slice(u0, u0 + sysm.nu)))
        x0 += sysm.nx
        u0 += sysm.nu
    return ControlAffineSystem(
        x=ca.vertcat(*xs),
        u=ca.vertcat(*us),
        f=ca.vertcat(*fs),
        G=ca.diagcat(*Gs),
        q=ca.vertcat(*qs),
        name=name,
        params=params,
        groups=groups,
        agents=agents,
    )
