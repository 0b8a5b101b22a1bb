"""Analysis tools: spectra, margins and stability of the designed systems."""

from etadesign.analysis.delay import PadeConvergence as PadeConvergence
from etadesign.analysis.delay import delay_eigenvalues as delay_eigenvalues
from etadesign.analysis.delay import delay_frequency_response as delay_frequency_response
from etadesign.analysis.delay import pade_convergence as pade_convergence
from etadesign.analysis.delay import pade_delay_eigenvalues as pade_delay_eigenvalues
from etadesign.analysis.delay import stability_boundary_scalar as stability_boundary_scalar
