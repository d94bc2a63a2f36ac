"""Learning from demonstration: GMM fit, GMR, encodings, a goal-stable policy and model files."""

from telerehab.learning.ellipse import (
    ConfidenceEllipse,
    EllipseScaling,
    component_ellipse,
    gaussian_ellipse,
)
from telerehab.learning.encodings import EncodedDemos, state_based, time_based
from telerehab.learning.errors import InvalidModelError, QueryError, TrainingDataError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.gmm_fit import GMMFit, fit_gmm, fit_gmm_detailed
from telerehab.learning.gmr import GMR
from telerehab.learning.model_io import FORMAT_NAME, FORMAT_VERSION, load_gmm, save_gmm
from telerehab.learning.model_selection import (
    ComponentSelection,
    SelectionCriterion,
    bic,
    n_free_parameters,
    select_n_components,
)
from telerehab.learning.stable_velocity_policy import StableBlendConfig, StableVelocityPolicy

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GMR",
    "ComponentSelection",
    "ConfidenceEllipse",
    "EllipseScaling",
    "EncodedDemos",
    "GMMFit",
    "GaussianMixtureModel",
    "InvalidModelError",
    "QueryError",
    "SelectionCriterion",
    "StableBlendConfig",
    "StableVelocityPolicy",
    "TrainingDataError",
    "bic",
    "component_ellipse",
    "fit_gmm",
    "fit_gmm_detailed",
    "gaussian_ellipse",
    "load_gmm",
    "n_free_parameters",
    "save_gmm",
    "select_n_components",
    "state_based",
    "time_based",
]
