"""Calibration to a filmed tip track: the fit file, the residuals, PETSc TAO, uncertainties.

The fit file's schema and the track CSV (:mod:`~chaints.calibration.spec`),
the model's tip at the film's times (:mod:`~chaints.calibration.track`),
covariance and correlation (:mod:`~chaints.calibration.uncertainty`), what a fit
computed (:mod:`~chaints.calibration.runs`) and its report
(:mod:`~chaints.calibration.report`): none of them needs PETSc. The
fit itself (:mod:`~chaints.calibration.fit`) runs TAO and the model over MPI.
"""
