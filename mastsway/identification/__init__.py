"""mastsway.identification: parameter analysis and parametric optimisation
(thesis chapters 6 and 7).

* :mod:`.spaces` -- parameter spaces Theta = Theta1 u Theta2 (section 7.2, Table 7.1);
* :mod:`.criterion` -- the criterion J of eq. 7.1 (weighted markers, window, time shift);
* :mod:`.measurement` -- the measured sway trace (recording pipeline or sway CSV);
* :mod:`.batch` -- batch evaluation of many parameter sets of one configuration;
* :mod:`.store` -- the crash-safe SQLite store that makes runs resumable;
* :mod:`.search` -- grid search, least-squares refinement, CMA-ES, identifiability;
* :mod:`.analysis` -- one-at-a-time sweeps (chapter 6) and Morris / Sobol sensitivity;
* :mod:`.plots` -- fit, grid, sweep and sensitivity figures;
* :mod:`.synthetic` -- synthetic QTM recordings at known parameters, for checks.
"""
