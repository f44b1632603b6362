r"""Prior-knowledge-informed preferential Bayesian optimization [Theiner2025prior]_."""

from botorch_pkpbo.likelihoods import SplitProbitLikelihood
from botorch_pkpbo.models import PriorInformedPairwiseGP

__version__ = "0.1.0"

__all__ = ["PriorInformedPairwiseGP", "SplitProbitLikelihood", "__version__"]
