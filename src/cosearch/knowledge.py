"""What one agent knows when it decides, and the paper's quantities computed from it.

The env's action values and observation features, the heuristics (greedy, paper,
independent, central) and the policies' budget checks all read P(f), t(f), ES(f), S_prob,
E_s and D from :class:`Knowledge`, so each formula has one home.

An agent knows its own belief p(a_i, .) (its Bayes updates), E(c) = sum_{j != i} E(a_j, c)
from the teammates' broadcasts delivered to it, its camera state and remaining budget, and
its teammates' last known viewpoints. The env builds a ``Knowledge`` from its state
(:meth:`cosearch.search.SearchBase.knowledge`); a policy from a decoded observation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple, overload

import numpy as np

from cosearch import _kernels
from cosearch.camera import CameraState
from cosearch.model import SearchModel
from cosearch.terms import coordination, examined_sums

__all__ = ["BUDGET_TOL", "ActionValues", "Knowledge", "fits_budget"]

BUDGET_TOL = 1e-9  # seconds: t(f) fits the remaining budget up to the rounding of sums


@overload
def fits_budget(end: float, budget: float) -> bool: ...
@overload
def fits_budget(end: np.ndarray, budget: float) -> np.ndarray: ...
def fits_budget(end: float | np.ndarray, budget: float) -> bool | np.ndarray:
    """Whether an operation ending at ``end`` (simulated seconds) is within the budget K:
    the one test of the dynamics, the action values and the policies."""
    return end <= budget + BUDGET_TOL


class ActionValues(NamedTuple):
    """What each action (move, look) of one agent is worth by what that agent knows (its
    own belief, its teammates' broadcasts, its clock); (len(MOVES), n_looks) arrays unless
    noted. Invalid moves get P = 0, t = inf, fits = False."""

    p_own: np.ndarray  # P(f) on the agent's own belief, eq (1)
    p_new: np.ndarray  # the same over cells no teammate has examined (E = 0)
    time: np.ndarray  # t(f), travel included
    fits: np.ndarray  # bool: a valid move and t(f) within the remaining budget
    sensible: np.ndarray  # (V,) S_prob of every viewpoint over the unexamined cells
    closer: np.ndarray  # (len(MOVES),) metres the move gains towards argmax sensible


class Knowledge:
    """One agent's knowledge at a decision; every array is computed on first use.

    The belief and the examined counts can be given over all n cells (``belief``: (n + 1,)
    normalised, c_out last; ``examined``: (n,)) or over the model's support cells, where
    beliefs have mass (``support_belief``, ``support_examined``; ``examined`` may then be a
    callable giving the (n,) counts, for the formulas that sum over every cell: ES, E_s).
    """

    def __init__(
        self,
        model: SearchModel,
        agent: int,
        state: CameraState,
        budget_left: float,
        mates: np.ndarray,
        *,
        belief: np.ndarray | None = None,
        examined: np.ndarray | Callable[[], np.ndarray] | None = None,
        support_belief: np.ndarray | None = None,
        support_examined: np.ndarray | None = None,
    ) -> None:
        if belief is None and support_belief is None:
            raise ValueError("Knowledge needs belief (all cells) or support_belief")
        if examined is None and support_examined is None:
            raise ValueError("Knowledge needs examined (all cells) or support_examined")
        self.model = model
        self.agent = agent
        self.state = state
        self.budget_left = budget_left
        self.mates = mates
        self._belief = belief
        self._examined = examined
        self._support_belief = support_belief
        self._support_examined = support_examined

    # -- what the agent knows, in either representation --------------------------------

    @property
    def belief(self) -> np.ndarray:
        """(n + 1,) the agent's normalised belief over the cells and c_out."""
        if self._belief is None:
            assert self._support_belief is not None
            cells = self.model.detection.support_cells
            out = np.zeros(self.model.n + 1)
            if cells is None:
                out[:-1] = self._support_belief
            else:
                out[cells] = self._support_belief
            out[-1] = 1.0 - self._support_belief.sum()
            self._belief = out
        return self._belief

    @property
    def examined(self) -> np.ndarray:
        """(n,) E(c) = sum_{j != i} E(a_j, c) as the agent knows it."""
        if callable(self._examined):
            self._examined = self._examined()
        if self._examined is None:
            raise ValueError("this Knowledge holds the examined counts on the support only")
        return self._examined

    @functools.cached_property
    def support_belief(self) -> np.ndarray:
        """The belief at the support positions (c_out left out)."""
        if self._support_belief is not None:
            return self._support_belief
        cells = self.model.detection.support_cells
        return self.belief[:-1] if cells is None else self.belief[cells]

    @functools.cached_property
    def support_examined(self) -> np.ndarray:
        """E(c) at the support positions."""
        if self._support_examined is not None:
            return self._support_examined
        cells = self.model.detection.support_cells
        return self.examined if cells is None else self.examined[cells]

    @functools.cached_property
    def _weights(self) -> np.ndarray:
        """(support, 2): the belief, and the belief on the cells no teammate examined."""
        own = self.support_belief
        return np.column_stack([own, own * (self.support_examined == 0)])

    # -- the paper's quantities --------------------------------------------------------

    def look_values(self, viewpoint: int) -> tuple[np.ndarray, np.ndarray]:
        """(P(f), P(f) on the unexamined cells) of every look at ``viewpoint``, eq (1):
        sum_c p(a_i, c) b(c, f), the second over the cells with E(c) = 0 (one product)."""
        both = np.empty((self.model.detection.n_looks, 2))
        _kernels.look_sums(self.model.detection.table(viewpoint).b_support, self._weights, both)
        return both[:, 0], both[:, 1]

    def detection_probabilities(self, viewpoint: int) -> np.ndarray:
        """P(f) of every look at ``viewpoint`` on the agent's belief, eq (1)."""
        return self.look_values(viewpoint)[0]

    @functools.cached_property
    def _state_look_times(self) -> np.ndarray:
        return self.model.costs[self.agent].look_times(self.state)

    def look_times(self, viewpoint: int) -> np.ndarray:
        """t(f) of every look at ``viewpoint`` from the agent's state, travel included, at
        the agent's own speed."""
        travel = self.model.costs[self.agent].travel_time(self.state.viewpoint, viewpoint)
        return self._state_look_times + travel

    def fits(self, times: np.ndarray) -> np.ndarray:
        """Whether operations of these t(f) end within the remaining budget."""
        return fits_budget(times, self.budget_left)

    def external_stimulus(self, viewpoint: int, normalised: bool = False) -> np.ndarray:
        """ES(f) = sum_{c in Omega(f)} E(c) of every look at ``viewpoint``, eq (6); with
        ``normalised`` the fraction of Omega(f) that some teammate examined, in [0, 1]."""
        omega = self.model.detection.table(viewpoint).omega
        return examined_sums(omega, self.examined, normalised)

    def sensible_probabilities(self, unexamined: bool = False) -> np.ndarray:
        """S_prob(x, y) = sum_{c in SS(x, y)} p(a_i, c) at every viewpoint, eq (7); with
        ``unexamined`` only over the cells no teammate examined."""
        return self.model.detection.sensed_support @ self._weights[:, int(unexamined)]

    def sensed_examination(self, normalised: bool = False) -> np.ndarray:
        """E_s(x, y) = sum_{c in SS(x, y)} E(c) at every viewpoint, eq (7); with
        ``normalised`` the fraction of SS(x, y) that some teammate examined."""
        return examined_sums(self.model.detection.sensed_matrix, self.examined, normalised)

    def action_values(self, known_repeats: np.ndarray | None = None) -> ActionValues:
        """P(f), t(f) and feasibility of every action (move, look), and where the
        unexamined sensible probability lies; ``known_repeats`` ((moves, looks) bool) marks
        operations the agent knows the team already did, worth nothing."""
        region, detection = self.model.region, self.model.detection
        dests = region.neighbours[self.state.viewpoint]
        both = np.empty((dests.size, detection.n_looks, 2))  # P(f), P(f) unexamined
        _kernels.move_look_sums(detection, dests, self._weights, both)
        p_own, p_new = both[..., 0], both[..., 1]
        # t(f) = inf for the invalid moves: their travel time is inf
        travel = self.model.costs[self.agent].travel_times(self.state.viewpoint, dests)
        time = self._state_look_times + travel[:, None]
        fits = self.fits(time)
        if known_repeats is not None:
            fits &= ~known_repeats
        sensible = self.sensible_probabilities(unexamined=True)
        dist = region.path_length[:, int(np.argmax(sensible))]
        v = self.state.viewpoint
        with np.errstate(invalid="ignore"):  # inf - inf off a disconnected lattice
            closer = dist[v] - dist[np.maximum(dests, 0)]
        closer = np.where((dests >= 0) & np.isfinite(closer), closer, 0.0)
        return ActionValues(p_own, p_new, time, fits, sensible, closer)

    def coordination(self, xy: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """D(x, y) = sum_{j != i} w_ij ||(x, y) - (x_j, y_j)|| at the viewpoints ``xy``
        ((V, 2) metres), eq (9), the teammates at their last known viewpoints."""
        return coordination(xy, xy[self.mates], weights)
