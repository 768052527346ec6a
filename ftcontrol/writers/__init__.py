"""Writers over a :class:`ftcontrol.result.SimResult`: metrics, time series, figures, rerun."""
