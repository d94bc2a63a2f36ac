"""Errors raised by the learning package, all subclasses of the project hierarchy."""

from telerehab.errors import DatasetError, ModelFileError, TelerehabError


class InvalidModelError(ModelFileError):
    """GMM parameters fail validation: shapes, priors, symmetry or positive definiteness."""


class TrainingDataError(DatasetError):
    """Training data cannot be fitted: bad shape, non-finite, too few points, a constant column."""


class QueryError(TelerehabError, ValueError):
    """A GMR or policy query has the wrong shape or non-finite values."""
