"""The estimator core: numpy-free hot path, standard library only, no clock, no I/O."""

from tireforce.estimator.core import Estimator
from tireforce.estimator.inputs import EstimatorInputs
from tireforce.estimator.outputs import EstimatorOutputs

__all__ = ["Estimator", "EstimatorInputs", "EstimatorOutputs"]
