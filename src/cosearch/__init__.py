"""cosearch: the multi-robot collaborative object search of Ye & Tsotsos, as a domain model.

This package is numpy/scipy only; the PettingZoo environment lives in ``cosearch.envs`` and
the policies in ``cosearch.agents``.
"""

from cosearch._checks import BELIEF_TOL
from cosearch.allocation import (
    allocation_detection_probability,
    lemma1_belief,
    sequential_detection_probability,
)
from cosearch.belief import Belief, CertainDetection, bayes_update, detection_probability
from cosearch.camera import CameraState
from cosearch.cost import CostModel
from cosearch.detection import DetectionModel, LookTable, Recognizer, visible_cells
from cosearch.distributions import (
    make_prior,
    misleading_distribution,
    sample_target,
    surface_cells,
    true_distribution,
    uniform_prior,
)
from cosearch.fusion import fuse_priors
from cosearch.knowledge import BUDGET_TOL, ActionValues, Knowledge, fits_budget
from cosearch.model import Episode, SearchModel
from cosearch.region import MOVES, Region, build_region, random_office_layout
from cosearch.scenario import LIMITS, Limits, Scenario, ScenarioError, load_scenario, scenario_names
from cosearch.sensing import AnalyticDetection, TableDetection, camera_basis, zoom_transform
from cosearch.team import DeliveredExamination, ExaminationMaps
from cosearch.terms import (
    coordination,
    examined_sums,
    external_stimulus,
    sensed_examination,
    sensible_probability,
    update_distance_weights,
)

__version__ = "0.1.0"

__all__ = [
    "BELIEF_TOL",
    "BUDGET_TOL",
    "LIMITS",
    "MOVES",
    "ActionValues",
    "AnalyticDetection",
    "Belief",
    "CameraState",
    "CertainDetection",
    "CostModel",
    "DeliveredExamination",
    "DetectionModel",
    "Episode",
    "ExaminationMaps",
    "Knowledge",
    "Limits",
    "LookTable",
    "Recognizer",
    "Region",
    "Scenario",
    "ScenarioError",
    "SearchModel",
    "TableDetection",
    "allocation_detection_probability",
    "bayes_update",
    "build_region",
    "camera_basis",
    "coordination",
    "detection_probability",
    "examined_sums",
    "external_stimulus",
    "fits_budget",
    "fuse_priors",
    "lemma1_belief",
    "load_scenario",
    "make_prior",
    "misleading_distribution",
    "random_office_layout",
    "sample_target",
    "scenario_names",
    "sensed_examination",
    "sensible_probability",
    "sequential_detection_probability",
    "surface_cells",
    "true_distribution",
    "uniform_prior",
    "update_distance_weights",
    "visible_cells",
    "zoom_transform",
]
