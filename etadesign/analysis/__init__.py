"""Analysis tools: spectra, margins and stability of the designed systems."""

from etadesign.analysis.delay import PadeConvergence as PadeConvergence
from etadesign.analysis.delay import delay_eigenvalues as delay_eigenvalues
from etadesign.analysis.delay import delay_frequency_response as delay_frequency_response
from etadesign.analysis.delay import pade_convergence as pade_convergence
from etadesign.analysis.delay import pade_delay_eigenvalues as pade_delay_eigenvalues
from etadesign.analysis.delay import stability_boundary_scalar as stability_boundary_scalar
from etadesign.analysis.margins import CharacteristicLoci as CharacteristicLoci
from etadesign.analysis.margins import Margins as Margins
from etadesign.analysis.margins import characteristic_loci as characteristic_loci
from etadesign.analysis.margins import closed_loop_rightmost_root as closed_loop_rightmost_root
from etadesign.analysis.margins import json_safe as json_safe
from etadesign.analysis.margins import mimo_margins as mimo_margins
from etadesign.analysis.margins import plot_loci as plot_loci
from etadesign.analysis.margins import siso_margins as siso_margins
from etadesign.analysis.modes import Mode as Mode
from etadesign.analysis.modes import electromechanical_modes as electromechanical_modes
from etadesign.analysis.modes import format_mode_table as format_mode_table
from etadesign.analysis.modes import mode_table as mode_table
