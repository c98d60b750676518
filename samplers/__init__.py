"""General MCMC and rejection samplers over log densities on R^m, with ArviZ output.

Independent of :mod:`bingham_bayes`. Kernels are pure ``init`` / ``step`` functions
(:mod:`samplers.base`), one algorithm per module:

- :mod:`samplers.rwm`: random-walk Metropolis, Haario-adaptive during warm-up;
- :mod:`samplers.independence`: independence Metropolis, normal or Student-t proposal;
- :mod:`samplers.rejection`: rejection sampling with a dominating envelope.

:func:`samplers.run` runs several chains of a kernel and returns
:class:`arviz.InferenceData`; diagnostics are ArviZ's (``arviz.rhat``, ``arviz.ess``).

Examples
--------
>>> import numpy as np
>>> import samplers
>>> idata = samplers.run(lambda x: -0.5 * x @ x, np.zeros(2), kernel=samplers.rwm.kernel(),
...                      draws=500, warmup=500, rng=0, progress=False)
>>> sorted(idata.posterior.data_vars)
['x0', 'x1']
"""

from samplers import independence, rejection, rwm
from samplers.base import Kernel
from samplers.run import run

__all__ = ["run", "Kernel", "rwm", "independence", "rejection"]
